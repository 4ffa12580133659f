"""Command-line flags generated from the settings dataclasses, and argv back to a config.

Every field of :class:`~rlaf_learn.experiments.train.TrainConfig`, of the
agent's :class:`~rlaf_learn.agents.q_learning.QConfig`, of the
:class:`~rlaf_learn.experiments.train.EvalConfig` and of each method's
``Settings`` becomes one flag, with the field's docstring as its help and the
field's default as the only default (flags default to "not given"). A flag
given on the command line overrides the value of ``--config FILE``, which
overrides the dataclass default; :func:`config_from_args` builds the
:class:`TrainConfig` and checks that every method flag belongs to the chosen
method.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import types
import typing
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Literal, get_args, get_origin

from rlaf_learn.agents.neural_config import DQNConfig, TD3Config
from rlaf_learn.agents.q_learning import QConfig
from rlaf_learn.experiments.config import EvalConfig, TrainConfig
from rlaf_learn.methods import METHODS
from rlaf_learn.settings import SettingError, field_docs, flag_name, from_json

__all__ = ["Option", "add_options", "config_from_args", "given_values", "settings_from_args",
           "settings_options", "train_options"]

#: Fields of TrainConfig that are not flags of their own (positional choices, or nested).
_NOT_FLAGS = ("env", "method", "settings")


@dataclass(frozen=True)
class Option:
    """One generated flag: where its value goes in the config, and what it takes."""

    flag: str
    path: tuple[str, ...]
    """Keys into the config's JSON form, e.g. ``("agent", "lr")``."""
    type: Any
    default: Any
    help: str
    group: str
    methods: tuple[str, ...] = ()
    """For a method setting: the methods that have it."""

    @property
    def dest(self) -> str:
        return "opt__" + "__".join(self.path)


def _walk(cls: type, path: tuple[str, ...], prefix: str, group: str,
          skip: Sequence[str] = ()) -> Iterable[Option]:
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    for f in dataclasses.fields(cls):
        if f.name in skip or not f.init:
            continue
        tp = hints[f.name]
        if isinstance(tp, type) and dataclasses.is_dataclass(tp):
            yield from _walk(tp, (*path, f.name), prefix + f.metadata.get("prefix", ""),
                             group)
            continue
        factory: Any = f.default_factory
        default = f.default if f.default is not dataclasses.MISSING else factory()
        flag = "--" + prefix + flag_name(f).removeprefix("--")
        yield Option(flag, (*path, f.name), tp, default, docs.get(f.name, ""), group)


def train_options() -> list[Option]:
    """Every flag of ``rlaf train`` that sets a config value, in help order."""
    opts = list(_walk(TrainConfig, (), "", "run",
                      skip=(*_NOT_FLAGS, "agent", "dqn", "td3", "evaluation")))
    opts += _walk(QConfig, ("agent",), "", "agent (tabular Q-learning)")
    # --max-episode-steps (the tabular agent's) serves every route: resolve() copies it.
    opts += _walk(DQNConfig, ("dqn",), "dqn-", "agent (--agent dqn)",
                  skip=("max_episode_steps",))
    opts += _walk(TD3Config, ("td3",), "td3-", "agent (--agent td3)",
                  skip=("max_episode_steps",))
    opts += _walk(EvalConfig, ("evaluation",), "", "evaluation")
    by_flag: dict[str, Option] = {}
    for name, method in METHODS.items():
        for o in _walk(method.Settings, ("settings",), "", ""):
            seen = by_flag.get(o.flag)
            if seen is None:
                by_flag[o.flag] = dataclasses.replace(o, methods=(name,))
            elif (seen.type, seen.default) == (o.type, o.default):
                by_flag[o.flag] = dataclasses.replace(seen, methods=(*seen.methods, name))
            else:  # two methods use one flag for different things: a bug of theirs
                raise TypeError(f"{o.flag} means different things in {seen.methods} and {name}")
    for o in by_flag.values():
        opts.append(dataclasses.replace(o, group="method settings: " + ", ".join(o.methods)))
    return opts


def _int(text: str) -> int:
    """An integer, also written ``1_000_000`` or ``1e6``."""
    try:
        return int(text)
    except ValueError:
        value = float(text)  # ValueError again for junk: argparse reports it
        if not math.isfinite(value) or value != int(value):
            raise ValueError(text) from None
        return int(value)


_int.__name__ = "integer"  # argparse names the type in its message


def _parser_for(tp: Any) -> tuple[Any, dict[str, Any]]:
    """``(type callable, extra add_argument kwargs)`` for a field type."""
    origin = get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        (inner,) = [a for a in get_args(tp) if a is not type(None)]
        conv, extra = _parser_for(inner)

        def optional(text: str) -> Any:
            return None if text.lower() in ("none", "null", "default") else conv(text)

        optional.__name__ = getattr(conv, "__name__", "value") + " or none"
        return optional, extra
    if origin is Literal:
        return str, {"choices": list(get_args(tp))}
    if tp is int:
        return _int, {}
    if tp is float:
        return float, {}
    if tp is str:
        return str, {}
    if origin is tuple and get_args(tp)[0] is int:
        def widths(text: str) -> tuple[int, ...]:
            return tuple(_int(part) for part in text.split(","))

        widths.__name__ = "comma-separated integers"
        return widths, {}
    raise TypeError(f"no command-line form for settings of type {tp!r}")


def add_options(parser: argparse.ArgumentParser, opts: Sequence[Option]) -> None:
    """Add the flags of ``opts`` to ``parser``, one argument group per ``Option.group``."""
    groups: dict[str, Any] = {}
    for o in opts:
        group = groups.get(o.group)
        if group is None:
            group = groups[o.group] = parser.add_argument_group(o.group)
        default = "per env" if o.default is None else o.default
        text = f"{o.help} (default: {default})".replace("%", "%%")
        if o.type is bool:
            group.add_argument(o.flag, dest=o.dest, action=argparse.BooleanOptionalAction,
                               default=argparse.SUPPRESS, help=text)
            continue
        conv, extra = _parser_for(o.type)
        metavar = None if "choices" in extra else o.path[-1].upper()
        group.add_argument(o.flag, dest=o.dest, type=conv, default=argparse.SUPPRESS,
                           metavar=metavar, help=text, **extra)


def given_values(args: argparse.Namespace, opts: Sequence[Option]) -> dict[Option, Any]:
    """The options given on the command line, with their values."""
    return {o: getattr(args, o.dest) for o in opts if hasattr(args, o.dest)}


def _nest(values: dict[Option, Any], data: dict[str, Any]) -> dict[str, Any]:
    """Put each value at its path into ``data`` (a copy the caller owns), in place."""
    for o, value in values.items():
        node = data
        for key in o.path[:-1]:
            child = node.get(key)
            if not isinstance(child, dict):
                node[key] = child = {}
            node = child
        node[o.path[-1]] = value
    return data


def _deep_copy_dicts(data: dict[str, Any]) -> dict[str, Any]:
    return {k: (_deep_copy_dicts(v) if isinstance(v, dict) else v) for k, v in data.items()}


def config_from_args(values: dict[Option, Any], env: str | None, method: str | None,
                     base: dict[str, Any] | None = None, where: str = "command line"
                     ) -> TrainConfig:
    """The :class:`TrainConfig` of the given flags on top of ``base`` (a config's JSON form).

    A method setting given for a method that does not have it is an error
    that names the methods that do.
    """
    data = _deep_copy_dicts(base or {})
    if env is not None:
        data["env"] = env
    if method is not None:
        if base is not None and data.get("method") != method:
            data.pop("settings", None)  # the saved settings belong to the saved method
        data["method"] = method
    data.setdefault("method", "dynamic")
    if "env" not in data:
        raise SettingError("`rlaf train` needs --env ENV_ID (or --config FILE)")
    chosen = str(data["method"])
    if chosen in METHODS:
        wrong = [o for o in values if o.methods and chosen not in o.methods]
        if wrong:
            o = wrong[0]
            raise SettingError(f"{o.flag} is a setting of {', '.join(o.methods)}, not of "
                               f"--method {chosen}; drop it or choose one of those methods")
    for o, value in values.items():
        if isinstance(value, float) and not math.isfinite(value):
            raise SettingError(f"{o.flag} {value}: must be a finite number")
    data = _nest(values, data)
    return TrainConfig.from_json(data, where)


def settings_options(cls: type, group: str) -> list[Option]:
    """The flags of a command's own settings dataclass ``cls`` (``rlaf transfer``'s
    distillation, ``rlaf validate-scoring``'s study), under the help heading ``group``."""
    return list(_walk(cls, (), "", group))


_S = typing.TypeVar("_S")


def settings_from_args(cls: type[_S], values: dict[Option, Any]) -> _S:
    """The settings ``cls`` with the ``values`` given for its :func:`settings_options`."""
    return from_json(cls, _nest(values, {}), "command line")
