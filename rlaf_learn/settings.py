"""Settings dataclasses: one default per setting, checked where it enters, JSON both ways.

Every configurable part of ``rlaf_learn`` (the agent, the evaluation, each
method) declares its settings as a frozen dataclass beside the code that uses
them, with a docstring under each field. This module is what they share:

- :func:`require` raises a :class:`SettingError` that names the setting both as
  the Python field and as its command-line flag, so the same check serves the
  Python API, ``rlaf train`` and a ``config.json``;
- :func:`from_json` rebuilds a (nested) settings dataclass from JSON, checking
  every key and type, so a damaged or hand-edited ``config.json`` gives a clear
  error instead of a traceback;
- :func:`field_docs` reads the field docstrings, from which the CLI generates
  its flags and help (``rlaf_learn.cli.options``), so no default or help text
  is written twice.

>>> from dataclasses import dataclass
>>> @dataclass(frozen=True)
... class Demo:
...     rate: float = 0.5
...     '''How fast.'''
...     def __post_init__(self) -> None:
...         require(0 < self.rate <= 1, "rate", self.rate, "must be in (0, 1]")
>>> Demo(2.0)
Traceback (most recent call last):
...
rlaf_learn.settings.SettingError: rate=2.0 (--rate) must be in (0, 1]
>>> from_json(Demo, {"rate": 0.25})
Demo(rate=0.25)
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import math
import textwrap
import types
import typing
from functools import cache
from typing import Any, Literal, TypeVar, get_args, get_origin

from rlaf_spec.errors import RlafError

__all__ = ["SettingError", "field_docs", "flag_name", "from_json", "require", "to_json"]

T = TypeVar("T")


class SettingError(RlafError):
    """A setting has a value it cannot take; the message names the setting and its flag."""


def flag_name(field: dataclasses.Field[Any]) -> str:
    """The command-line flag of a settings field: ``metadata["flag"]`` or ``--field-name``."""
    return str(field.metadata.get("flag", "--" + field.name.replace("_", "-")))


def require(ok: bool, name: str, value: Any, message: str, flag: str | None = None) -> None:
    """Raise :class:`SettingError` ``"name=value (--flag) message"`` unless ``ok``."""
    if not ok:
        flag = flag or "--" + name.replace("_", "-")
        raise SettingError(f"{name}={value!r} ({flag}) {message}")


def require_fields(obj: Any, checks: dict[str, tuple[bool, str]]) -> None:
    """Check several fields of a settings dataclass: ``{name: (ok, message)}``."""
    flags = {f.name: flag_name(f) for f in dataclasses.fields(obj)}
    for name, (ok, message) in checks.items():
        require(ok, name, getattr(obj, name), message, flags[name])


@cache
def field_docs(cls: type) -> dict[str, str]:
    """The docstring under each field of the dataclass ``cls`` (and its bases), by name.

    >>> from rlaf_learn.agents.q_learning import QConfig
    >>> field_docs(QConfig)["gamma"]
    "Discount factor (also of the reward model's segment returns)."
    """
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError, SyntaxError):  # no source (e.g. made at run time)
            continue
        body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
        for node, nxt in zip(body, body[1:], strict=False):
            if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
                    and isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant)
                    and isinstance(nxt.value.value, str)):
                docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def to_json(obj: Any) -> dict[str, Any]:
    """A settings dataclass as a JSON object (nested dataclasses as nested objects)."""
    return dataclasses.asdict(obj)


def _type_name(tp: Any) -> str:
    if get_origin(tp) is Literal:
        return " or ".join(repr(a) for a in get_args(tp))
    return {int: "an integer", float: "a number", bool: "true or false", str: "a string",
            type(None): "null"}.get(tp, getattr(tp, "__name__", str(tp)))


def _convert(tp: Any, value: Any, where: str) -> Any:
    origin = get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        options = get_args(tp)
        if value is None and type(None) in options:
            return None
        for option in options:
            if option is type(None):
                continue
            try:
                return _convert(option, value, where)
            except SettingError:
                pass
        raise SettingError(f"{where}: expected {' or '.join(_type_name(o) for o in options)}, "
                           f"got {value!r}")
    if origin is Literal:
        if value not in get_args(tp) or isinstance(value, bool):
            raise SettingError(f"{where}: expected {_type_name(tp)}, got {value!r}")
        return value
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return from_json(tp, value, where)
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise SettingError(f"{where}: expected a list, got {value!r}")
        (item,) = {a for a in get_args(tp) if a is not Ellipsis}
        return tuple(_convert(item, v, f"{where}[{i}]") for i, v in enumerate(value))
    if tp is bool:
        if not isinstance(value, bool):
            raise SettingError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise SettingError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float) \
                or not math.isfinite(value):
            raise SettingError(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise SettingError(f"{where}: expected a string, got {value!r}")
        return value
    if tp is Any:
        return value
    raise TypeError(f"settings field of unsupported type {tp!r} at {where}")


def _nested(f: dataclasses.Field[Any], tp: Any, value: Any, where: str) -> Any:
    """:func:`_convert` of one field; a nested settings object's flags carry the field's
    ``metadata["prefix"]`` (``--reward-lr``), and so do its errors."""
    prefix = f.metadata.get("prefix")
    if not prefix:
        return _convert(tp, value, where)
    try:
        return _convert(tp, value, where)
    except SettingError as exc:
        raise SettingError(str(exc).replace(" (--", f" (--{prefix}", 1)) from None


def from_json(cls: type[T], data: Any, where: str = "config") -> T:
    """An instance of the settings dataclass ``cls`` from ``data``, every key and type checked.

    Missing keys take their defaults; an unknown key, a wrong type or a value
    the dataclass refuses raises :class:`SettingError` naming where it is.
    """
    if not isinstance(data, dict):
        raise SettingError(f"{where}: expected a JSON object, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)  # type: ignore[arg-type]
              if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise SettingError(f"{where}: unknown setting{'s' * (len(unknown) > 1)} "
                           f"{', '.join(unknown)}; known: {', '.join(fields)}")
    kwargs = {name: _nested(fields[name], hints[name], value, f"{where}.{name}")
              for name, value in data.items()}
    return cls(**kwargs)
