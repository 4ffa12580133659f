"""rlaf_learn: learning from automaton feedback, by stage of the pipeline.

- :mod:`rlaf_learn.envs`: the benchmark environments (they know nothing of DFAs),
- :mod:`rlaf_learn.tasks`: env x DFA as a product MDP, ground truth, the exact planner,
- :mod:`rlaf_learn.agents`: the agents (tabular Q-learning),
- :mod:`rlaf_learn.feedback`: trajectories, DFA scores, preferences, the reward model,
- :mod:`rlaf_learn.methods`: where each method's reward comes from,
- :mod:`rlaf_learn.experiments`: training runs, comparison grids, reports, plots,
- :mod:`rlaf_learn.cli`: argv to a config, and the terminal; nothing else.

Each package imports only the ones listed above it. The Python API that the
CLI, the comparison runner, the demo and the reproduction all call
(:func:`train` for one run; :func:`grid` and :func:`compare` for a comparison;
:class:`Task` and :func:`register_task` for your own environment,
docs/your-environment.md):

>>> import rlaf_learn, tempfile
>>> config = rlaf_learn.TrainConfig(env="rlaf/IronSword-v0", method="crm", steps=60_000)
>>> with tempfile.TemporaryDirectory() as out:
...     summary = rlaf_learn.train(config, out)
>>> summary["success_rate"], summary["mean_length"]
(1.0, 23.0)

Errors: a user's mistake (a setting, a spec, an env id, a run folder) raises an
:class:`~rlaf_spec.errors.RlafError` whose message says where, what and how to
fix it (the CLI prints it as one line, exit status 2); a library function
called against its contract (arrays of the wrong shape, say) raises
``ValueError`` or ``TypeError``, as Python code does.

Importing this package registers the ``rlaf/`` gymnasium environments; it
does not import torch (only learning a reward does).
"""

from rlaf_learn.envs.registry import register_envs as _register_envs

_register_envs()

from rlaf_learn.agents.q_learning import QConfig  # noqa: E402
from rlaf_learn.experiments.compare import CompareResult, compare  # noqa: E402
from rlaf_learn.experiments.config import EvalConfig, TrainConfig  # noqa: E402
from rlaf_learn.experiments.grid import Job, grid  # noqa: E402
from rlaf_learn.experiments.train import resume, train  # noqa: E402
from rlaf_learn.tasks.task import Task, register_task  # noqa: E402

__all__ = ["CompareResult", "EvalConfig", "Job", "QConfig", "Task", "TrainConfig", "compare",
           "grid", "register_task", "resume", "train"]
