"""Reference worker: ltlf2dfa 2.0.0 + MONA as a line-oriented JSON service.

Run with the reference venv (``.venv-ref/bin/python``), never imported by the
main venv: ltlf2dfa's ``lark`` must not meet ours. ``client.py`` starts it as
a subprocess.

Protocol. The worker prints one line ``{"ready": true, ...}`` (or
``{"ready": false, "error": ...}``) on start, then reads JSON lines on stdin::

    {"id": "seq_2", "formula": "F(p1 & F(p2))", "props": ["p1", "p2"],
     "timeout": 60, "full": false, "dfa": true, "compact": false}

``formula`` is in OUR syntax (DESIGN 2.1/2.2); the worker translates it with
``ltlf.py`` (sugar expanded, ``W`` rewritten, fully parenthesised, atoms
renamed; ``compact`` also rewrites ``G``/``R``/``->``/``<->``, see
``ltlf.to_ltlf2dfa``). ``props`` defaults to the formula's atoms, sorted.
``full`` asks to also time ltlf2dfa's complete ``to_dfa()`` (MONA plus the
sympy guard simplification that yields its DOT output); ``dfa: false`` (for
timing only) leaves out the DFA, whose MONA listing can be huge (resp_10:
435 MB), and keeps only ``mona_states``. For each request it prints::

    {"id": ..., "ok": true, "props": [...], "ltlf2dfa_formula": "...",
     "mona_states": 4, "initial": 1, "accepting": [3],
     "transitions": [[src, pattern, dst], ...],
     "empty_trace_accepted": false, "time_mona_s": 0.004, "time_to_dfa_s": null}

MONA's convention, read off its output: state 0 is an extra start state that
reads one dummy letter (all its edges are ``X...``) before the trace, so the
DFA "proper" starts in ``initial`` = the target of state 0. A trace is then
accepted iff reading it from ``initial`` ends in ``accepting``; when
``initial`` itself is accepting, ltlf2dfa accepts the empty trace, which our
semantics excludes (the client re-minimises on non-empty traces). A
``pattern`` is MONA's BDD path re-ordered to ``props``: one character per
prop, ``1`` true, ``0`` false, ``X`` either. Patterns of a state are disjoint
and cover all letters.

Failures come back as ``{"id": ..., "ok": false, "kind": ..., "error": "..."}``
with ``kind`` one of ``timeout``, ``mona-crash`` (MONA died: a limitation of
the reference, not a verdict) or ``error``. Timing excludes the worker's
start-up: ``time_mona_s`` is ``to_dfa(mona_dfa_out=True)`` (MONA program,
MONA run, its listing), ``time_to_dfa_s`` the full ``to_dfa()`` (null, with
``to_dfa_error``, when that alone failed or ran out of time).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from typing import Any

from ltlf import atoms as formula_atoms
from ltlf import expand, parse, to_ltlf2dfa


class _Timeout(BaseException):  # BaseException: no `except Exception` may eat it
    """The per-formula budget ran out (raised from SIGALRM)."""


_children: list[subprocess.Popen[Any]] = []
_mona_memory_bytes = 0
_last_mona: tuple[int | None, str] = (None, "")  # exit status and stderr of the last MONA run


class _TrackedPopen(subprocess.Popen):  # type: ignore[type-arg]
    """ltlf2dfa's Popen for MONA, made killable and bounded.

    ltlf2dfa starts MONA in a new session with a fixed 30 s limit and no way
    to stop it from outside; we record the process (to kill its group when our
    own per-formula timeout fires), drop the fixed limit in favour of ours,
    and cap MONA's address space so a blow-up fails instead of swapping.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        def pre_exec() -> None:
            os.setsid()
            if _mona_memory_bytes:
                resource.setrlimit(resource.RLIMIT_AS, (_mona_memory_bytes, _mona_memory_bytes))

        kwargs["preexec_fn"] = pre_exec
        super().__init__(*args, **kwargs)
        _children.append(self)

    def communicate(self, input: Any = None, timeout: float | None = None) -> Any:
        global _last_mona
        out, err = super().communicate(input)
        _last_mona = (self.returncode, err or "")
        return out, err


def _kill_children() -> None:
    while _children:
        proc = _children.pop()
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


# --- MONA's textual DFA -----------------------------------------------------------------------

_FREE = re.compile(r"^DFA for formula with free variables:(.*)$")
_INITIAL = re.compile(r"^Initial state:\s*(\d+)\s*$")
_ACCEPTING = re.compile(r"^Accepting states:(.*)$")
_COUNT = re.compile(r"^Automaton has (\d+) states?\b")
_EDGE = re.compile(r"^State (\d+):\s*([01X]*)\s*->\s*state (\d+)\s*$")


class MonaOutputError(ValueError):
    """MONA's output is not the DFA listing we expect."""


class MonaCrash(RuntimeError):
    """MONA died or printed nothing (seen: glibc's "buffer overflow detected" on
    MB-sized formulas, the address-space cap)."""


def parse_mona(text: str) -> dict[str, Any]:
    """Parse the DFA that ``mona -q -u -w`` prints.

    Returns ``free_vars`` (MONA's variable order of the guard strings),
    ``initial``, ``accepting``, ``states`` and ``edges`` ``(src, guard, dst)``.
    Lines after the transition list (counter-examples, satisfying examples)
    are ignored.
    """
    free: list[str] | None = None
    initial = states = None
    accepting: list[int] | None = None
    edges: list[tuple[int, str, int]] = []
    for line in text.splitlines():
        line = line.rstrip()
        if m := _FREE.match(line):
            free = m.group(1).split()
        elif m := _INITIAL.match(line):
            initial = int(m.group(1))
        elif m := _ACCEPTING.match(line):
            accepting = [int(x) for x in m.group(1).split()]
        elif m := _COUNT.match(line):
            states = int(m.group(1))
        elif m := _EDGE.match(line):
            edges.append((int(m.group(1)), m.group(2), int(m.group(3))))
    if free is None or initial is None or accepting is None or states is None or not edges:
        head = text.strip().splitlines()[:3]
        raise MonaOutputError(f"unexpected MONA output: {head!r}")
    for src, guard, dst in edges:
        if len(guard) != len(free) or not (0 <= src < states and 0 <= dst < states):
            raise MonaOutputError(f"bad edge State {src}: {guard} -> state {dst}")
    return {"free_vars": free, "initial": initial, "accepting": accepting,
            "states": states, "edges": edges}


def explicit(mona: dict[str, Any], props: list[str]) -> dict[str, Any]:
    """MONA's DFA in our terms: skip the dummy letter, guards over ``props``."""
    var_index = []
    for var in mona["free_vars"]:
        if not re.fullmatch(r"P\d+", var) or int(var[1:]) >= len(props):
            raise MonaOutputError(f"unexpected MONA variable {var!r}")
        var_index.append(int(var[1:]))
    start = mona["initial"]
    targets = {dst for src, _, dst in mona["edges"] if src == start}
    if len(targets) != 1:
        raise MonaOutputError(f"MONA's start state reads a real letter: {sorted(targets)}")
    transitions = []
    for src, guard, dst in mona["edges"]:
        pattern = ["X"] * len(props)
        for pos, ch in zip(var_index, guard, strict=True):
            pattern[pos] = ch
        transitions.append([src, "".join(pattern), dst])
    initial = targets.pop()
    return {"mona_states": mona["states"], "initial": initial,
            "accepting": sorted(mona["accepting"]), "transitions": transitions,
            "empty_trace_accepted": initial in mona["accepting"]}


# --- the service ------------------------------------------------------------------------------


def _on_alarm(signum: int, frame: Any) -> None:
    raise _Timeout()


def _timed(timeout: float, fn: Any, *args: Any, **kwargs: Any) -> tuple[Any, float]:
    """``fn(*args, **kwargs)`` and its wall time; raises ``_Timeout`` after ``timeout`` s.

    ltlf2dfa prints diagnostics to stdout, which is our protocol channel, so
    its prints go to stderr.
    """
    signal.setitimer(signal.ITIMER_REAL, timeout)
    try:
        with contextlib.redirect_stdout(sys.stderr):
            t0 = time.perf_counter()
            value = fn(*args, **kwargs)
            elapsed = time.perf_counter() - t0
        return value, elapsed
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        _kill_children()


def handle(request: dict[str, Any], ltlf_parser: Any, core: Any) -> dict[str, Any]:
    """Answer one request (see the module docstring).

    The MONA run and the full ``to_dfa()`` each get the whole timeout; if only
    the second runs out, the DFA is still returned, with ``time_to_dfa_s``
    null and ``to_dfa_error`` set.
    """
    ident = request.get("id")
    ours = parse(request["formula"])
    props = list(request.get("props") or sorted(formula_atoms(ours)))
    missing = formula_atoms(ours) - set(props)
    if missing:
        raise ValueError(f"atoms {sorted(missing)} are not among the props {props}")
    text = to_ltlf2dfa(expand(ours), props, compact=bool(request.get("compact")))
    timeout = float(request.get("timeout") or 0)
    formula = ltlf_parser(text)
    if request.get("program"):
        # Only ltlf2dfa's MONA program (its MSO encoding), for timing MONA alone.
        from ltlf2dfa.base import MonaProgram

        return {"id": ident, "ok": True, "props": props, "ltlf2dfa_formula": text,
                "program": MonaProgram(formula).mona_program()}
    raw, time_mona = _timed(timeout, core.to_dfa, formula, mona_dfa_out=True)
    if not isinstance(raw, str) or not raw:
        status, err = _last_mona
        raise MonaCrash(f"MONA exit status {status}: {err.strip()[-300:] or 'no output'}")
    result: dict[str, Any] = {"id": ident, "ok": True, "props": props, "ltlf2dfa_formula": text}
    if request.get("dfa", True):
        result.update(explicit(parse_mona(raw), props))
    else:
        count = re.search(r"^Automaton has (\d+) states?\b", raw, re.MULTILINE)
        if count is None:
            raise MonaOutputError(f"unexpected MONA output: {raw.splitlines()[:3]!r}")
        result["mona_states"] = int(count.group(1))
    result.update(time_mona_s=time_mona, time_to_dfa_s=None)
    del raw
    if request.get("full"):
        try:
            _, result["time_to_dfa_s"] = _timed(timeout, core.to_dfa, ltlf_parser(text))
        except _Timeout:
            result["to_dfa_error"] = f"timeout ({timeout:g} s)"
        except Exception as exc:
            result["to_dfa_error"] = f"{type(exc).__name__}: {exc}"
    return result


def main() -> int:
    global _mona_memory_bytes
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mona-memory-mb", type=int, default=4096,
                    help="address-space cap of each MONA run (0: none)")
    args = ap.parse_args()
    _mona_memory_bytes = args.mona_memory_mb * 2**20

    def emit(obj: dict[str, Any]) -> None:
        sys.stdout.write(json.dumps(obj) + "\n")
        sys.stdout.flush()

    if shutil.which("mona") is None:
        emit({"ready": False, "error": "the `mona` program is not on PATH (Debian: apt-get "
              "install mona; or run `make reference`)"})
        return 1
    try:
        from importlib.metadata import version

        import ltlf2dfa.ltlf2dfa as core
        from ltlf2dfa.parser.ltlf import LTLfParser
    except ImportError as exc:
        emit({"ready": False, "error": f"cannot import ltlf2dfa ({exc}); run `make reference`"})
        return 1
    # ltlf2dfa writes its MONA program to a fixed file in its package dir, so
    # two workers (pytest -n 2) would overwrite each other's input: give each
    # its own directory.
    workdir = tempfile.mkdtemp(prefix="rlaf-ltlf2dfa-")
    core.PACKAGE_DIR = workdir
    core.Popen = _TrackedPopen
    signal.signal(signal.SIGALRM, _on_alarm)
    # Let a SIGTERM from the client unwind through `finally`, which kills MONA.
    signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(1))
    ltlf_parser = LTLfParser()
    emit({"ready": True, "ltlf2dfa": version("ltlf2dfa"), "mona": shutil.which("mona"),
          "pid": os.getpid()})
    try:
        for line in sys.stdin:
            if not line.strip():
                continue
            request: dict[str, Any] = {}
            try:
                request = json.loads(line)
                emit(handle(request, ltlf_parser, core))
            except MonaCrash as exc:
                emit({"id": request.get("id"), "ok": False, "kind": "mona-crash",
                      "error": str(exc)})
            except _Timeout:
                emit({"id": request.get("id"), "ok": False, "kind": "timeout",
                      "error": f"ltlf2dfa took longer than {request.get('timeout')} s"})
            except Exception as exc:  # report and carry on with the next formula
                emit({"id": request.get("id"), "ok": False, "kind": "error",
                      "error": f"{type(exc).__name__}: {exc}"})
    finally:
        _kill_children()
        shutil.rmtree(workdir, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
