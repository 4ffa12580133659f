"""`rlaf check`, `rlaf compile`, `rlaf render`: the spec side of the command line.

Registered into the `rlaf` dispatcher (:mod:`rlaf_learn.cli`); this module
imports nothing from rlaf_learn and no torch.

Output files: the format follows the suffix of ``-o`` (``.json``, ``.dot`` /
``.gv``, ``.svg``, ``.png``, ``.pdf``); ``rlaf compile --format`` may name it
instead, and a ``--format`` that contradicts a known suffix is an error. An
output is never written over the spec it comes from (whatever the spelling,
symlink or hard link), never into a folder that does not exist, and always
atomically: a temporary file in the same folder, renamed into place.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import stat
import sys
import tempfile
import time
from pathlib import Path
from typing import Literal, assert_never, get_args

import graphviz

from rlaf_spec import analysis
from rlaf_spec.compile import DEFAULT_MAX_STATES, compile
from rlaf_spec.dfa import DFA
from rlaf_spec.errors import RlafError
from rlaf_spec.render import to_dot, to_svg
from rlaf_spec.shipped import spec_argument
from rlaf_spec.spec import load_spec

__all__ = ["Format", "format_for", "load_dfa", "register", "write_output"]

Format = Literal["json", "dot", "svg", "png", "pdf"]
#: What `rlaf render` draws (`rlaf compile` writes every :data:`Format`).
Drawing = Literal["svg", "png", "pdf", "dot"]

#: Output suffix -> format.
SUFFIXES: dict[str, Format] = {
    ".json": "json", ".dot": "dot", ".gv": "dot", ".svg": "svg", ".png": "png", ".pdf": "pdf",
}
_BINARY: frozenset[Format] = frozenset({"png", "pdf"})


# Past this many states the per-state subgoal listing is unreadable (and
# would print thousands of guards).
MAX_CHECK_LISTING = 200
#: Longest formula `rlaf check --formula` repeats in its summary line.
MAX_LABEL = 80

def _positive(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {n}")
    return n


def _add_source(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", nargs="?", metavar="SPEC.ltl", type=spec_argument,
                   help="a spec file, or the name of a shipped task (e.g. dungeon_quest)")
    p.add_argument("--formula", metavar="TEXT", help="a bare formula instead of a spec file")
    p.add_argument("--max-states", type=_positive, default=DEFAULT_MAX_STATES, metavar="N",
                   help=f"stop with an error past N states (default {DEFAULT_MAX_STATES})")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the spec commands to the `rlaf` dispatcher."""
    p = sub.add_parser("check", help="parse and compile a spec, print a summary")
    _add_source(p)
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("compile", help="compile a spec to JSON, DOT, SVG, PNG or PDF")
    _add_source(p)
    p.add_argument("--format", choices=get_args(Format), default=None,
                   help="output format (default: from the suffix of -o, else json)")
    p.add_argument("-o", "--out", metavar="OUT",
                   help="write here instead of stdout (`-o -` is stdout)")
    p.set_defaults(func=cmd_compile)

    p = sub.add_parser("render", help="draw a spec's DFA (SVG, PNG, PDF or DOT, by suffix)")
    _add_source(p)
    p.add_argument("-o", "--out", metavar="OUT.svg", required=True,
                   help="the picture to write; its suffix (.svg, .png, .pdf, .dot) picks "
                   "the format")
    p.set_defaults(func=cmd_render)


def load_dfa(args: argparse.Namespace) -> DFA:
    """The DFA named on the command line: ``SPEC`` or ``--formula TEXT``."""
    if (args.spec is None) == (args.formula is None):
        raise RlafError("give either a spec file or --formula TEXT (exactly one)")
    if args.spec == "":
        raise RlafError("the spec file name is empty")
    if args.formula is not None:
        return compile(args.formula, max_states=args.max_states)
    return load_spec(args.spec, max_states=args.max_states).dfa


# --------------------------------------------------------------------------
# Formats


def _suffix_list(formats: tuple[str, ...]) -> str:
    return ", ".join(s for s, f in SUFFIXES.items() if f in formats)


def format_for(out: str | None, requested: Format | None, *,
               allowed: tuple[Format, ...] = get_args(Format)) -> Format:
    """The format to write to ``out`` (``None``: stdout) when ``requested`` was asked for.

    The suffix of ``out`` decides when nothing is requested; a request that
    contradicts a known suffix is an :class:`RlafError`, and so is a suffix
    outside ``allowed`` with no request.

    >>> format_for("dfa.png", None), format_for(None, None), format_for("x.txt", "dot")
    ('png', 'json', 'dot')
    """
    if out is None:
        return requested or "json"
    suffix = Path(out).suffix.lower()
    by_suffix = SUFFIXES.get(suffix)
    if by_suffix is not None and requested is not None and by_suffix != requested:
        article = "an" if by_suffix == "svg" else "a"
        raise RlafError(f"{_q(out)} is named as {article} {by_suffix.upper()} file but --format is "
                        f"{requested}; change the suffix or drop --format")
    fmt = requested or by_suffix
    if fmt is None or fmt not in allowed:
        shown = f"`{suffix}`" if suffix else "no suffix"
        extra = ", or give --format" if allowed == get_args(Format) else ""
        raise RlafError(f"cannot tell the format of {_q(out)} from its suffix ({_q(shown)}); "
                        f"use one of {_suffix_list(allowed)}{extra}")
    return fmt


def _pipe(dot: str, fmt: Literal["png", "pdf"]) -> bytes:
    try:
        data: bytes = graphviz.Source(dot).pipe(format=fmt)
    except graphviz.ExecutableNotFound:
        raise RlafError(f"rendering {fmt.upper()} needs graphviz's `dot` program, which is not "
                        "on PATH; install it (Debian: apt-get install graphviz) or write .dot"
                        ) from None
    except graphviz.CalledProcessError as exc:
        raise RlafError(f"dot failed: {exc.stderr}") from None
    return data


def _encode(dfa: DFA, fmt: Format) -> bytes:
    """``dfa`` in format ``fmt``, as the bytes of the output file."""
    match fmt:
        case "json":
            return (json.dumps(dfa.to_json(), indent=2) + "\n").encode("utf-8")
        case "dot":
            return to_dot(dfa).encode("utf-8")
        case "svg":
            return to_svg(dfa).encode("utf-8")
        case "png" | "pdf":
            return _pipe(to_dot(dfa), fmt)
        case _:
            assert_never(fmt)


# --------------------------------------------------------------------------
# Output files


def _output_target(out: str, spec: str | None) -> Path:
    """Where ``-o out`` writes (symlinks followed), refused if that is the spec or unwritable."""
    target = Path(os.path.realpath(out))
    if spec is not None:
        same = os.path.realpath(spec) == str(target)
        with contextlib.suppress(OSError):  # a missing output or spec is not the same file
            same = same or os.path.samefile(spec, target)  # hard links, bind mounts
        if same:
            raise RlafError(f"refusing to write {_q(out)}: it is the spec file {_q(spec)} itself; "
                            "choose another output name")
    try:
        info = target.stat()
    except FileNotFoundError:
        info = None
    except NotADirectoryError:
        raise _no_folder(out) from None
    except OSError as exc:
        raise RlafError(f"cannot write {_q(out)}: {_reason(exc)}") from None
    if info is not None and stat.S_ISDIR(info.st_mode):
        raise RlafError(f"cannot write {_q(out)}: it is a folder; give a file name in it, "
                        f"e.g. {Path(out) / 'dfa.svg'}")
    parent = target.parent
    shown = Path(out).parent
    if not parent.is_dir():
        raise _no_folder(out)
    if info is not None and stat.S_ISREG(info.st_mode) and not os.access(target, os.W_OK):
        raise RlafError(f"cannot write {_q(out)}: the file is read-only")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise RlafError(f"cannot write {_q(out)}: no permission to write in {_q(shown)}")
    return target


def _q(path: object) -> str:
    """A path for a one-line message: control characters (a newline in a name) as ``?``."""
    return "".join(c if c.isprintable() else "?" for c in str(path))


def _reason(exc: OSError) -> str:
    """``exc``'s reason in the lower case of the rest of a message: "permission denied"."""
    text = exc.strerror or str(exc)
    return text[:1].lower() + text[1:]


def _no_folder(out: str) -> RlafError:
    """The error for an ``out`` whose folder is missing or is a file."""
    shown = Path(out).parent
    ancestor = shown
    while not os.path.lexists(ancestor) and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if os.path.lexists(ancestor) and not ancestor.is_dir():
        return RlafError(f"cannot write {_q(out)}: {_q(ancestor)} is a file, not a folder")
    return RlafError(f"cannot write {_q(out)}: the folder {_q(shown)} does not exist")


def write_output(data: bytes, out: str, *, spec: str | None = None) -> Path:
    """Write ``data`` to ``out`` atomically (a temporary file renamed into place).

    Refuses (:class:`RlafError`) to write over ``spec``, into a missing folder
    or a folder without write permission. A FIFO or device named as ``out``
    is written to directly, as a stream.
    """
    target = _output_target(out, spec)
    try:
        info: os.stat_result | None = target.stat()
    except FileNotFoundError:
        info = None
    try:
        if info is not None and not stat.S_ISREG(info.st_mode):
            with open(target, "wb") as f:  # a FIFO or device: nothing to rename over
                f.write(data)
            return target
        if info is not None:
            mode = stat.S_IMODE(info.st_mode)
        else:
            umask = os.umask(0)
            os.umask(umask)
            mode = 0o666 & ~umask
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            os.chmod(tmp, mode)
            os.replace(tmp, target)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError as exc:
        raise RlafError(f"cannot write {_q(out)}: {_reason(exc)}") from None
    return target


def _emit(data: bytes, fmt: Format, out: str | None, spec: str | None) -> None:
    if out is None:
        if fmt in _BINARY and sys.stdout.isatty():
            raise RlafError(f"{fmt.upper()} is binary; give -o FILE.{fmt} to write it to a file")
        if fmt not in _BINARY:
            sys.stdout.write(data.decode("utf-8"))
            return
        sys.stdout.flush()
        sys.stdout.buffer.write(data)
        sys.stdout.buffer.flush()
        return
    write_output(data, out, spec=spec)
    print(f"wrote {_q(out)}", file=sys.stderr)


# --------------------------------------------------------------------------
# Commands


def cmd_check(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    dfa = load_dfa(args)
    elapsed = time.perf_counter() - t0
    dist = analysis.distances(dfa)
    sinks = sorted(analysis.rejecting_sinks(dfa))
    edges = dfa.edge_count()  # counted on the diagrams: no guard is printed
    label = dfa.name or args.formula
    if len(label) > MAX_LABEL:  # a generated formula can be megabytes long
        label = label[:MAX_LABEL - 3] + "..."
    print(f"{label}: ok ({elapsed * 1000:.1f} ms)")
    print(f"  propositions: {', '.join(dfa.props) or '(none)'}")
    for g in dfa.exclusive:
        print(f"  exclusive:    {', '.join(sorted(g))}")
    print(f"  states:       {dfa.states} ({edges} edges), initial {dfa.initial}")
    print(f"  accepting:    {', '.join(map(str, sorted(dfa.accepting))) or '(none)'}")
    print(f"  rejecting sinks: {', '.join(map(str, sinks)) or '(none)'}")
    d0 = dist[dfa.initial]
    if d0 == float("inf"):
        print("  the formula is unsatisfiable: no trace is accepted")
        return 0
    print(f"  shortest accepted trace: {int(d0)} letters")
    if dfa.states > MAX_CHECK_LISTING:
        print(f"  subgoal order: not listed for more than {MAX_CHECK_LISTING} states "
              "(see `rlaf compile --format json`)")
        return 0
    order = analysis.subgoal_order(dfa)
    if order:
        print("  subgoal order (distance to acceptance: states -> next subgoals):")
        for step in order:
            goals = ", ".join(sorted(step.subgoals)) or "(any letter)"
            states = ", ".join(map(str, step.states))
            print(f"    {step.distance}: {states} -> {goals}")
    return 0


def cmd_compile(args: argparse.Namespace) -> int:
    if args.out == "-":  # the usual spelling of standard output
        args.out = None
    if args.out is not None:
        _output_target(args.out, args.spec)  # refuse before a long compile, not after
    fmt = format_for(args.out, args.format)
    _emit(_encode(load_dfa(args), fmt), fmt, args.out, args.spec)
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    drawings: tuple[Format, ...] = get_args(Drawing)
    _output_target(args.out, args.spec)
    if Path(args.out).suffix.lower() == ".json":
        raise RlafError(f"render draws pictures ({_suffix_list(drawings)}); for JSON run "
                        "`rlaf compile SPEC --format json`")
    fmt = format_for(args.out, None, allowed=drawings)
    _emit(_encode(load_dfa(args), fmt), fmt, args.out, args.spec)
    return 0
