"""A task is an environment, a labelling function and a spec: the user's way in.

Any gymnasium environment becomes an rlaf task with a *labeller*, a function
``labeller(env, obs, info) -> set[str]`` naming the propositions true in the
state the env is in (``env`` is the **unwrapped** environment, so the
labeller can read its attributes, e.g. ``env.desc`` of FrozenLake; ``obs`` and
``info`` are what ``reset`` or ``step`` just returned), and a ``.ltl`` spec
over those propositions. Optional:

- ``distance(env, prop) -> float``: how far the env's current state is from
  the nearest state where ``prop`` holds (the subtask score's ``d``); on the
  tabular route the default is the shortest path on the enumerated graph; on
  the neural route :class:`UserDistances` calls it after every reset and step
  and puts the distances in ``info`` (what ``online``'s potential reads),
- ``state_key(env) -> hashable``: what identifies the env's state, for the
  tabular route (default: the observation, when the observation space is
  ``Discrete``),
- ``env_kwargs``: keyword arguments of the env's constructor,
- ``max_episode_steps``: the step limit (default: the gymnasium registration's).

``env`` is a gymnasium id (``"FrozenLake-v1"``), ``"package.module:Class"``,
or a callable returning an env. The labeller, distance and state key may be
given as functions or as ``"package.module:function"`` import paths (the form
``rlaf train --labeller`` takes and ``config.json`` records).

:class:`Task` carries what both training routes need: the tabular route
enumerates the env's model (:mod:`rlaf_learn.tasks.enumerate`,
:meth:`Task.tabular_product`); a neural agent steps
:meth:`Task.product_env`, the product wrapper with the checked labeller.
:func:`register_task` gives a task a name that ``TrainConfig(env=NAME)`` and
``rlaf solve NAME`` accept.

>>> task = Task(env="FrozenLake-v1", env_kwargs={"is_slippery": False},
...             labeller=lambda env, obs, info: {"goal"} if obs == 15 else set(),
...             spec="F goal")
>>> from rlaf_learn.tasks.solve import optimal_steps
>>> optimal_steps(task.tabular_product())
6
"""

from __future__ import annotations

import difflib
import importlib
import json
import logging
import math
import os
import re
import sys
from collections.abc import Callable, Collection, Hashable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, NoReturn, SupportsFloat

import gymnasium as gym
import numpy as np

from rlaf_learn.envs.base import TabularModel
from rlaf_learn.envs.registry import ENVS, entry
from rlaf_learn.tasks.enumerate import DEFAULT_MAX_STATES, enumerate_model
from rlaf_learn.tasks.product import STOCHASTIC_METHODS, ProductWrapper, TabularProduct
from rlaf_spec import DFA, Spec, compile, load_spec
from rlaf_spec.errors import RlafError

__all__ = ["DISTANCES_INFO", "TASKS", "CheckedLabeller", "Labeller", "Task", "UserDistances",
           "check_method", "get_task",
           "is_user_env", "load_callable", "make_user_env", "parse_env_kwargs", "register_task",
           "neural_product", "portable_fields", "tabular_product"]

log = logging.getLogger(__name__)

#: ``labeller(env, obs, info) -> the set of true propositions`` (``env`` unwrapped).
Labeller = Callable[[gym.Env[Any, Any], Any, dict[str, Any]], Collection[str]]
#: ``distance(env, prop) -> float`` from the env's current state.
Distance = Callable[[gym.Env[Any, Any], str], float]
#: ``state_key(env) -> a hashable that identifies the env's state``.
StateKey = Callable[[gym.Env[Any, Any]], Hashable]

#: Episodes after which a spec proposition the labeller never produced is warned about.
WARN_AFTER_EPISODES = 20

#: The ``info`` key of :class:`UserDistances`: a float64 array, one distance a ``dfa.props``.
DISTANCES_INFO = "distances"


def load_callable(path: str, flag: str) -> Callable[..., Any]:
    """The callable at ``"package.module:name"`` (``name`` may be dotted), found on
    ``sys.path`` or in the current folder; any failure is one :class:`RlafError` line
    naming ``flag`` and saying what to fix.
    """
    module_name, sep, attr = path.partition(":")
    if not sep or not module_name or not attr:
        raise RlafError(f"{flag} {path!r}: expected package.module:function (a module, a "
                        "colon, a name in it), e.g. my_labels:label")
    try:
        module = _import(module_name)
    except ModuleNotFoundError as exc:
        if exc.name is not None and module_name.startswith(exc.name):
            raise RlafError(f"{flag} {path}: no module named {exc.name!r} on the Python path "
                            f"or in the current folder {os.getcwd()}; check the spelling or "
                            "run from the folder that holds it") from None
        raise RlafError(f"{flag} {path}: importing {module_name} failed: {exc}") from None
    except Exception as exc:  # the user's module raised while importing
        raise RlafError(f"{flag} {path}: importing {module_name} raised "
                        f"{type(exc).__name__}: {exc}") from None
    obj: Any = module
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            names = [n for n in dir(module) if not n.startswith("_")]
            close = difflib.get_close_matches(part, names, n=1)
            hint = f"; did you mean {module_name}:{close[0]}?" if close else ""
            raise RlafError(f"{flag} {path}: {module_name} has no {attr!r}{hint}") from None
    if not callable(obj):
        raise RlafError(f"{flag} {path}: {attr} is of type {type(obj).__name__}, not a "
                        "function")
    fn: Callable[..., Any] = obj
    return fn


def _import(name: str) -> Any:
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        # The `rlaf` console script does not put the current folder on sys.path
        # (`python -m` does); a user's labeller module beside their spec is found there.
        cwd = os.getcwd()
        if exc.name is None or not name.startswith(exc.name) or cwd in sys.path:
            raise
        sys.path.append(cwd)
        return importlib.import_module(name)


def import_path(obj: Any) -> str | None:
    """``"module:qualname"`` of a module-level function or class, when importing it gives
    ``obj`` back (so a config can name it); ``None`` for lambdas and local functions."""
    if isinstance(obj, str):
        return obj
    module, qual = getattr(obj, "__module__", None), getattr(obj, "__qualname__", "")
    if not module or module == "__main__" or "<" in qual:
        return None
    try:
        found: Any = importlib.import_module(module)
        for part in qual.split("."):
            found = getattr(found, part)
    except (ImportError, AttributeError):
        return None
    return f"{module}:{qual}" if found is obj else None


def parse_env_kwargs(text: str | None, flag: str = "--env-kwargs") -> dict[str, Any]:
    """The JSON object of ``--env-kwargs`` as a dict (``None``: no arguments)."""
    if text is None:
        return {}
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise RlafError(f"{flag} {text!r}: not JSON ({exc.msg} at character {exc.pos}); "
                        """give an object, e.g. '{"is_slippery": false}'""") from None
    if not isinstance(data, dict):
        raise RlafError(f"{flag} {text!r}: expected a JSON object of keyword arguments, "
                        f"got {type(data).__name__}")
    return data


def is_user_env(env: str) -> bool:
    """Whether ``env`` names a user's env (anything but an rlaf/ id)."""
    return env not in ENVS


def make_user_env(env: str | Callable[..., gym.Env[Any, Any]],
                  kwargs: Mapping[str, Any] | None = None) -> gym.Env[Any, Any]:
    """Make ``env``: a gymnasium id, ``"package.module:Class"`` or a factory, with ``kwargs``."""
    kwargs = dict(kwargs or {})
    if isinstance(env, str):
        check_env_name(env)
    try:
        if callable(env):
            made = env(**kwargs)
        elif _is_class_path(env):
            made = load_callable(env, "--env")(**kwargs)
        else:
            made = gym.make(env, **kwargs)
    except RlafError:
        raise
    except gym.error.Error as exc:
        raise RlafError(f"--env {env}: {exc}") from None
    except TypeError as exc:
        raise RlafError(f"--env {env} with --env-kwargs {json.dumps(kwargs)}: {exc}") from None
    if not isinstance(made, gym.Env):
        raise RlafError(f"--env {env}: made a {type(made).__name__}, not a gymnasium.Env")
    return made


def _is_class_path(env: str) -> bool:
    """``package.module:Class`` (not gymnasium's own ``module:EnvId-v0`` form)."""
    _, sep, attr = env.partition(":")
    return bool(sep) and re.fullmatch(r"[A-Za-z_][\w.]*", attr) is not None \
        and re.search(r"-v\d+$", attr) is None


def check_env_name(env: str) -> None:
    """A gymnasium id must be registered (``module:Class`` and ``module:EnvId`` are
    checked when made); an unknown one names the closest registered id."""
    if ":" in env or env in gym.registry:
        return
    if env.startswith("rlaf/"):
        entry(env)  # raises, listing the rlaf ids
    close = difflib.get_close_matches(env, list(gym.registry), n=1)
    hint = f"; did you mean {close[0]}?" if close else ""
    raise RlafError(f"--env {env}: no gymnasium environment of that id is registered{hint} "
                    "(give an installed gymnasium id, package.module:Class, or a "
                    "register_task name)")


def _text(where: str | Callable[[], str]) -> str:
    return where() if callable(where) else where


class CheckedLabeller:
    """A user's labeller whose every answer is checked against the spec's propositions.

    A result that is not a set of strings, or that names a proposition the
    spec does not declare, raises :class:`RlafError` saying where (``where``
    tells the state) and what. :meth:`unseen` lists the spec's propositions
    it has never produced, for the warning.
    """

    def __init__(self, fn: Labeller, props: Collection[str], name: str) -> None:
        self.fn, self.props, self.name = fn, frozenset(props), name
        self.seen: set[str] = set()

    def __call__(self, env: gym.Env[Any, Any], obs: Any, info: dict[str, Any],
                 where: str | Callable[[], str] = "") -> frozenset[str]:
        try:
            out = self.fn(env, obs, info)
        except RlafError:
            raise
        except Exception as exc:
            raise RlafError(f"labeller {self.name}{_text(where)} raised "
                            f"{type(exc).__name__}: {exc}") from None
        if isinstance(out, set | frozenset) and out <= self.props:  # the usual case, fast
            self.seen |= out
            return frozenset(out)
        self._refuse(out, _text(where))

    def _refuse(self, out: Any, where: str) -> NoReturn:
        """The error of a result that is not a set of the spec's propositions."""
        if not isinstance(out, set | frozenset):
            raise RlafError(f"labeller {self.name}{where} returned {out!r} (of type "
                            f"{type(out).__name__}); it must return a set of proposition "
                            "names, e.g. {'goal'} or set()")
        bad = [x for x in out if not isinstance(x, str)]
        if bad:
            raise RlafError(f"labeller {self.name}{where} returned {bad[0]!r} (of type "
                            f"{type(bad[0]).__name__}) in its set; propositions are names "
                            "(strings) the spec declares")
        unknown = sorted(out - self.props)
        if unknown:
            close = difflib.get_close_matches(unknown[0], self.props, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise RlafError(f"labeller {self.name}{where} returned {unknown[0]!r}, which the "
                            f"spec does not declare (it declares {', '.join(sorted(self.props))})"
                            f"{hint}")
        raise AssertionError("unreachable: a set of declared propositions is accepted")

    def unseen(self) -> list[str]:
        """The spec's propositions this labeller has never made true."""
        return sorted(self.props - self.seen)

    def warn_unseen(self, after: str) -> None:
        """Log one warning naming the spec propositions never produced (if any)."""
        missing = self.unseen()
        if missing:
            log.warning("labeller %s never made %s true %s: the spec's task may be "
                        "impossible; check the labeller", self.name, ", ".join(missing), after)


def _spec_dfa(spec: Any) -> DFA:
    if isinstance(spec, DFA):
        return spec
    if isinstance(spec, Spec):
        return spec.dfa
    if isinstance(spec, os.PathLike) or (isinstance(spec, str) and spec.endswith(".ltl")):
        return load_spec(os.fspath(spec)).dfa
    if isinstance(spec, str):
        return compile(spec)  # a bare formula
    raise RlafError(f"spec={spec!r}: expected a .ltl path, a formula, a Spec or a DFA")


@dataclass(frozen=True, eq=False)
class Task:
    """An environment, its labelling function and a spec (see the module docstring).

    ``spec`` is a ``.ltl`` path, a bare formula (``"seq(gift, goal)"``), a
    :class:`~rlaf_spec.Spec` or a :class:`~rlaf_spec.DFA`.
    """

    env: str | Callable[..., gym.Env[Any, Any]]
    labeller: Labeller | str
    spec: str | os.PathLike[str] | Spec | DFA
    distance: Distance | str | None = None
    state_key: StateKey | str | None = None
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    max_episode_steps: int | None = None
    max_states: int = DEFAULT_MAX_STATES
    """Size limit of the enumerated tabular model (env states)."""

    @cached_property
    def dfa(self) -> DFA:
        """The spec's DFA."""
        return _spec_dfa(self.spec)

    @property
    def env_name(self) -> str:
        """How the env is named in messages."""
        return self.env if isinstance(self.env, str) else getattr(
            self.env, "__qualname__", type(self.env).__name__)

    def _fn(self, value: Any, flag: str) -> Callable[..., Any] | None:
        if value is None or callable(value):
            return value
        return load_callable(str(value), flag)

    def checked_labeller(self) -> CheckedLabeller:
        """The labeller, checked against the spec's propositions on every call."""
        fn = self._fn(self.labeller, "--labeller")
        assert fn is not None
        name = self.labeller if isinstance(self.labeller, str) else getattr(
            fn, "__qualname__", repr(fn))
        return CheckedLabeller(fn, self.dfa.props, name)

    def distance_fn(self) -> Distance | None:
        """The distance function, imported if given as a path."""
        return self._fn(self.distance, "--distance-function")

    @property
    def distance_name(self) -> str:
        """How the distance function is named in messages."""
        fn = self.distance
        return fn if isinstance(fn, str) else getattr(fn, "__qualname__", repr(fn))

    def state_key_fn(self) -> StateKey | None:
        """The state key function, imported if given as a path."""
        return self._fn(self.state_key, "--state-key")

    def make_env(self) -> gym.Env[Any, Any]:
        """A fresh env (wrappers of ``gym.make`` included)."""
        return make_user_env(self.env, self.env_kwargs)

    def step_limit(self, env: gym.Env[Any, Any] | None = None) -> int | None:
        """``max_episode_steps``, else that of the env's gymnasium registration."""
        if self.max_episode_steps is not None:
            return self.max_episode_steps
        if env is not None and env.spec is not None:
            return env.spec.max_episode_steps
        if isinstance(self.env, str) and self.env in gym.registry:
            return gym.spec(self.env).max_episode_steps
        return None

    def tabular_model(self, seed: int = 0) -> TabularModel:
        """The env's reachable model (:func:`~rlaf_learn.tasks.enumerate.enumerate_model`).

        A spec proposition that no reachable state makes true is logged as a warning.
        """
        labeller = self.checked_labeller()
        env = self.make_env()
        try:
            model = enumerate_model(env, labeller, self.dfa.props,
                                    state_key=self.state_key_fn(),
                                    distance=self.distance_fn(), max_states=self.max_states,
                                    seed=seed, name=self.env_name)
        finally:
            env.close()
        labeller.warn_unseen(f"in any of the {model.valid_states.size} reachable states")
        return model

    def tabular_product(self, seed: int = 0, max_episode_steps: int | None = None
                        ) -> TabularProduct:
        """The product of the enumerated model and the spec's DFA, as arrays."""
        return TabularProduct(self.tabular_model(seed), self.dfa, None,
                              max_episode_steps or self.step_limit())

    def product_env(self, **kwargs: Any) -> gym.Env[Any, Any]:
        """The env times the DFA as a gymnasium env (:class:`ProductWrapper`), with the
        checked labeller; a spec proposition it never produces is warned about once after
        the first episodes. ``kwargs`` go to the wrapper (``observation=``, ``reward=``).
        With a distance function, ``info`` also has the distances (:class:`UserDistances`).
        """
        env = self.make_env()
        limit = self.step_limit(env)
        if limit is not None and env.spec is not None and env.spec.max_episode_steps is None:
            env = gym.wrappers.TimeLimit(env, limit)
        checked = self.checked_labeller()
        inner = env.unwrapped

        def labeller(obs: Any, info: dict[str, Any]) -> frozenset[str]:
            return checked(inner, obs, info, lambda: f" on observation {obs!r}")

        product: ProductWrapper | UserDistances = ProductWrapper(env, self.dfa, labeller,
                                                                 **kwargs)
        distance = self.distance_fn()
        if distance is not None:
            product = UserDistances(product, self.dfa, distance, self.distance_name)
        return LabelCoverage(product, checked)


class UserDistances(gym.Wrapper[Any, Any, Any, Any]):
    """Puts the user's distances in ``info[DISTANCES_INFO]`` after every reset and step.

    ``distance(env.unwrapped, p)`` for each ``p`` of ``dfa.props``, in that
    order, as a float64 array: how far the env's state just reached is from
    the nearest state where ``p`` holds. The neural agents store them with
    each transition (:class:`~rlaf_learn.agents.replay.ReplayBuffer`), and
    ``online``'s potential reads them. A result that is not a finite number
    >= 0, or a raise, is one :class:`RlafError` line naming the function and
    the proposition (unlike the tabular route, no ``inf``: a network cannot
    learn from it; give a large finite number where a proposition cannot hold).
    """

    def __init__(self, env: gym.Env[Any, Any], dfa: DFA, distance: Distance, name: str) -> None:
        super().__init__(env)
        self.dfa, self.distance, self.name = dfa, distance, name
        self.distance_props: tuple[str, ...] = tuple(dfa.props)
        self._steps, self._where = 0, "after reset"

    def distances(self) -> np.ndarray:
        """The distances of the env's current state, one a proposition of ``dfa.props``."""
        inner = self.env.unwrapped
        out = np.empty(len(self.distance_props), np.float64)
        for i, p in enumerate(self.distance_props):
            try:
                d = self.distance(inner, p)
            except RlafError:
                raise
            except Exception as exc:
                raise RlafError(f"distance function {self.name} raised {type(exc).__name__} "
                                f"for {p!r} {self._where}: {exc}") from None
            if isinstance(d, bool) or not isinstance(d, int | float | np.integer | np.floating) \
                    or not math.isfinite(d) or d < 0:
                raise RlafError(f"distance function {self.name} returned {d!r} for {p!r} "
                                f"{self._where}; on the neural route a distance is a finite "
                                "number >= 0 (give a large finite one where the proposition "
                                "cannot hold)")
            out[i] = d
        return out

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._steps, self._where = 0, "after reset"
        return obs, {**info, DISTANCES_INFO: self.distances()}

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._steps += 1
        self._where = f"after step {self._steps}"
        return obs, reward, terminated, truncated, {**info, DISTANCES_INFO: self.distances()}


class LabelCoverage(gym.Wrapper[Any, Any, Any, Any]):
    """Warns once, after :data:`WARN_AFTER_EPISODES` episodes, about the spec's propositions
    the labeller has never made true (the task may be impossible as labelled)."""

    def __init__(self, env: ProductWrapper | UserDistances, labeller: CheckedLabeller) -> None:
        super().__init__(env)
        self.labeller, self.episodes, self.warned = labeller, 0, False
        self.dfa = env.dfa  # what the agents read of a product

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        if self.episodes >= WARN_AFTER_EPISODES and not self.warned:
            self.warned = True
            self.labeller.warn_unseen(f"in the first {self.episodes} episodes")
        self.episodes += 1
        return self.env.reset(seed=seed, options=options)


#: Tasks registered by name (:func:`register_task`), in this process.
TASKS: dict[str, Task] = {}


def register_task(name: str, env: str | Callable[..., gym.Env[Any, Any]], labeller: Any,
                  spec: Any, **kwargs: Any) -> Task:
    """Register a :class:`Task` under ``name`` (``kwargs``: the other fields of Task).

    ``TrainConfig(env=name)`` and ``rlaf_learn.tasks.solve.solve(name)`` then
    use it. Registering a name again replaces the task; an rlaf/ id cannot be
    taken.
    """
    if name in ENVS:
        raise RlafError(f"{name} is an rlaf environment; give the task another name")
    task = Task(env=env, labeller=labeller, spec=spec, **kwargs)
    TASKS[name] = task
    return task


def get_task(env: str, labeller: str | None = None, spec: str | None = None,
             distance: str | None = None, state_key: str | None = None,
             env_kwargs: str | None = None, max_episode_steps: int | None = None) -> Task:
    """The task of a user's env named in a config: a registered task (whose fields the
    given ones override), or a gymnasium id / ``module:Class`` with a labeller and a spec.
    """
    kwargs = parse_env_kwargs(env_kwargs)
    base = TASKS.get(env)
    if base is not None:
        return Task(env=base.env, labeller=labeller or base.labeller, spec=spec or base.spec,
                    distance=distance or base.distance, state_key=state_key or base.state_key,
                    env_kwargs={**base.env_kwargs, **kwargs},
                    max_episode_steps=max_episode_steps or base.max_episode_steps,
                    max_states=base.max_states)
    check_env_name(env)
    if labeller is None:
        known = [e for e in ENVS if e.lower() == env.lower()
                 or e.lower().removeprefix("rlaf/") == env.lower()]
        hint = (f"did you mean {known[0]}? " if known else "")
        raise RlafError(f"{env} is not an rlaf environment; {hint}to train on your own env "
                        "give --labeller package.module:function and --spec FILE.ltl "
                        "(docs/your-environment.md)")
    if spec is None:
        raise RlafError(f"{env} has no default spec; give --spec FILE.ltl")
    if not Path(spec).is_file():
        raise RlafError(f"--spec {spec}: no such file")
    return Task(env=env, labeller=labeller, spec=spec, distance=distance,
                state_key=state_key, env_kwargs=kwargs, max_episode_steps=max_episode_steps)


def tabular_product(env: str, spec: str | None = None, labeller: str | None = None,
                    distance: str | None = None, state_key: str | None = None,
                    env_kwargs: str | None = None, max_episode_steps: int | None = None
                    ) -> TabularProduct:
    """The tabular product of a config's env: an rlaf id's model, or a user env enumerated."""
    if not is_user_env(env):
        return TabularProduct.from_env(env, spec)
    task = get_task(env, labeller, spec, distance, state_key, env_kwargs, max_episode_steps)
    return task.tabular_product(max_episode_steps=max_episode_steps)


def neural_product(env: str, spec: str | None = None, labeller: str | None = None,
                   distance: str | None = None, state_key: str | None = None,
                   env_kwargs: str | None = None, max_episode_steps: int | None = None
                   ) -> gym.Env[Any, Any]:
    """The product of a config's env as a gymnasium env with ``{"env": obs, "dfa": q}``
    observations (the neural route): an rlaf id with its spec, or a user env's task."""
    if not is_user_env(env):
        made = gym.make(env, max_episode_steps=max_episode_steps)
        return ProductWrapper(made, spec, observation="dict")
    task = get_task(env, labeller, spec, distance, state_key, env_kwargs, max_episode_steps)
    return task.product_env(observation="dict")


def check_method(product: TabularProduct, method: str, env: str) -> None:
    """A stochastic model trains only the methods that take expectations over next states."""
    if product.stochastic and method not in STOCHASTIC_METHODS:
        raise RlafError(f"{env} is stochastic and --method {method} needs a deterministic "
                        f"model; choose one of {', '.join(STOCHASTIC_METHODS)}")


def portable_fields(env: str) -> dict[str, Any]:
    """The config fields that name the registered task ``env`` by import paths, so that its
    ``config.json`` reruns in a process that never registered it; ``{}`` for a name that is
    not a registered task, and when a part has no import path (a lambda, a function of
    ``__main__``, a spec given as a formula), which is logged."""
    task = TASKS.get(env)
    if task is None:
        return {}
    parts = {"labeller": task.labeller, "env": task.env, "distance_function": task.distance,
             "state_key": task.state_key}  # config field: the task's part
    names = {k: None if v is None else import_path(v) for k, v in parts.items()}
    spec = os.fspath(task.spec) if isinstance(task.spec, os.PathLike) or (
        isinstance(task.spec, str) and task.spec.endswith(".ltl")) else None
    lost = [k for k, v in names.items() if v is None and parts[k] is not None]
    if spec is None:
        lost.append("spec")
    if lost or task.max_states != DEFAULT_MAX_STATES:
        log.warning("config.json names the registered task %r: its %s cannot be written as "
                    "an import path, so rerunning the config needs register_task(%r, ...) "
                    "first", env, ", ".join(lost) or "max_states", env)
        return {}
    return {**names, "spec": spec,
            "env_kwargs": json.dumps(dict(task.env_kwargs)) if task.env_kwargs else None}
