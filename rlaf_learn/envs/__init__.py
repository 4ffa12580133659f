"""The rlaf environments: grid worlds, their continuous versions, mountain car, warehouse.

Importing :mod:`rlaf_learn` registers them all under ``rlaf/`` (see
:mod:`rlaf_learn.envs.registry` and ``docs/environments.md``). They know
nothing of DFAs: each exposes ``labels()`` / ``info["labels"]`` and
``distance(prop)``; the discrete ones also their whole :class:`TabularModel`.
"""

from rlaf_learn.envs.base import LabelledEnv, TabularEnv, TabularModel, graph_distances
from rlaf_learn.envs.continuous import ContinuousGridWorld
from rlaf_learn.envs.grid import GridWorld
from rlaf_learn.envs.mountain_car import MountainCarCollection
from rlaf_learn.envs.registry import ENVS, EnvEntry, env_ids, register_envs, spec_path, specs_dir
from rlaf_learn.envs.warehouse import WarehouseRobotics

__all__ = [
    "ENVS", "ContinuousGridWorld", "EnvEntry", "GridWorld", "LabelledEnv",
    "MountainCarCollection", "TabularEnv", "TabularModel", "WarehouseRobotics",
    "env_ids", "graph_distances", "register_envs", "spec_path", "specs_dir",
]
