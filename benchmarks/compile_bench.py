"""Compile speed: our compiler against ltlf2dfa 2.0.0 + MONA, formula by formula.

Measures, in one run:

- every formula of the public set (``tests/data/ltlf_public.tsv``, a copy of
  ``shared/benchmarks/ltlf_public.tsv``) and the six shipped specs: our
  ``rlaf_spec.compile`` in-process (median of ``--runs`` after a warm-up) and
  ltlf2dfa in its reference worker (``tests/reference``), timed inside the
  worker so process start-up is excluded: the full ``to_dfa()`` (MONA, then
  sympy simplifying every guard for the DOT output: what a user of ltlf2dfa
  waits for) and ``to_dfa(mona_dfa_out=True)`` (MONA's listing only);
- the scale targets (our side must stay under 2 s each): ``seq`` of 24
  props, ``F(a & X^10 b)`` (1025 states), six response obligations (65
  states, 12 props);
- the scale families of issue 9 (``tests/data/ltlf_scale.tsv``, a copy of
  ``shared/benchmarks/ltlf_scale.tsv``) and wider families of our own (12-20
  props, hundreds to thousands of states, counts known in closed form): our
  compile (the DFA with guards as decision diagrams, what ``rlaf check``
  needs), our ``to_json()`` (every guard printed), and MONA alone on
  ltlf2dfa's MSO encoding of the formula (``mona -q -u FILE``, best of 3
  runs, process start included, ``--mona-timeout`` seconds per run).

ltlf2dfa gets the formula as written (``W`` and the sequence sugar expanded
into plain LTLf, see ``tests/reference/ltlf.py``); it has no mutually
exclusive letters, so specs are compared over the full alphabet
(``compile(str(spec.formula))``), and the spec's own DFA (exclusive letters)
is timed beside it. Each ltlf2dfa run has ``--timeout`` seconds.

Usage::

    .venv/bin/python benchmarks/compile_bench.py [--quick] [--timeout 60] [--runs 5]
        [--mona-timeout 30] [--scale-only] [--no-reference] [--markdown docs/benchmarks-compile.md]
    .venv/bin/python benchmarks/compile_bench.py --fuzz 2000
    .venv/bin/python benchmarks/compile_bench.py --json-digests before.json  # then after.json

``--json-digests FILE`` writes the SHA-256 of ``json.dumps(dfa.to_json())``
for each DFA of a fixed set (the public and scale formulas, our families,
the shipped specs, 400 fuzz formulas and 100 with exclusive letters): run it
on two checkouts and compare the files to show a serialiser change leaves
the JSON byte-identical.

The scale section gives wall and CPU times side by side (ours: this
process's CPU time; MONA: its process's, from ``getrusage``): on shared
cores the CPU times are the stable comparison.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import math
import os
import platform
import random
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import rlaf_spec

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from reference.client import (  # noqa: E402
    Reference,
    ReferenceFailure,
    ReferenceTiming,
    ReferenceUnavailable,
)

PUBLIC = ROOT / "tests" / "data" / "ltlf_public.tsv"
SCALE_TSV = ROOT / "tests" / "data" / "ltlf_scale.tsv"
SCALE_LIMIT_S = 2.0
JSON_MAX_EDGES = 600_000  # to_json is timed up to this many edges
JSON_RUNS = 3  # to_json: best of this many runs, each from a cold guard table
EDGES_PER_S_GOAL = 50_000
MONA_RATIO_GOAL = 3.0


def _conj(parts: list[str]) -> str:
    return " & ".join(parts)


def own_families() -> list[tuple[str, str, str, int]]:
    """Wider families of our own: (family, id, formula, minimal states in closed form)."""
    out: list[tuple[str, str, str, int]] = []
    for n in (6, 7, 8):  # 2n props, 2^n + 2 states
        out.append(("arbiter+", f"arbiter_{n}", _conj(
            [f"G(r{i} -> F g{i})" for i in range(1, n + 1)]
            + [f"G(!(g{i} & g{j}))" for i in range(1, n + 1) for j in range(i + 1, n + 1)]),
            2 ** n + 2))
    n = 9  # 18 props, 514 states
    out.append(("nextmutex+", f"nextmutex_{n}", _conj(
        [f"G(X a{i} -> b{i})" for i in range(1, n + 1)]
        + [f"G(!(X a{i} & X a{j}))" for i in range(1, n + 1) for j in range(i + 1, n + 1)]),
        2 ** n + 2))
    for n in (5, 6):  # 2n props, 3^n states
        out.append(("allseq+", f"allseq_{n}",
                    "all(" + ", ".join(f"seq(k{i}, d{i})" for i in range(1, n + 1)) + ")", 3 ** n))
    for k in (6, 8):  # 2k props, 2^k (k + 1) states
        out.append(("fseq", f"fseq_{k}", _conj([f"F p{i}" for i in range(1, k + 1)])
                    + " & seq(" + ", ".join(f"q{i}" for i in range(1, k + 1)) + ")",
                    2 ** k * (k + 1)))
    for n in (10, 12):  # all nested in seq: every set of pending items, then z: 2^n + 1
        items = ", ".join(f"p{i}" for i in range(1, n + 1))
        out.append(("seqall", f"seqall_{n}", f"seq(all({items}), z)", 2 ** n + 1))
    out.append(("respavoid", "respavoid_8", _conj(
        [f"G(r{i} -> F g{i})" for i in range(1, 9)] + ["G !h1", "G !h2"]), 2 ** 8 + 2))
    out.append(("wideseq", "wideseq_15", "seq(" + ", ".join(f"p{i}" for i in range(1, 16))
                + ") & " + _conj([f"G !h{i}" for i in range(1, 6)]), 17))
    return out


@dataclass
class ScaleRow:
    """One formula of the scale section: wall and CPU times side by side."""

    family: str
    ident: str
    formula: str
    props: int
    states: int
    expected: int
    compile_s: float
    compile_cpu: float
    edges: int
    json_s: float | None
    json_cpu: float | None
    mona_s: float | None
    mona_cpu: float | None
    mona_note: str = ""
    tsv: bool = False

    @property
    def ratio(self) -> float | None:
        """Our compile wall time over MONA's (the goal: at most 3)."""
        return self.compile_s / self.mona_s if self.mona_s else None

    @property
    def cpu_ratio(self) -> float | None:
        """Our compile CPU time over MONA's process's."""
        return self.compile_cpu / self.mona_cpu if self.mona_cpu else None


def mona_alone(ref: Reference, text: str, timeout: float,
               runs: int = 3) -> tuple[float | None, float | None, str]:
    """Best wall time and best CPU time of ``mona -q -u`` on ltlf2dfa's MONA program.

    Process start included; the CPU time is the child's user + system time.
    """
    try:
        program = ref.mona_program(text)
    except ReferenceFailure as exc:
        return None, None, f"{exc.kind}"
    with tempfile.TemporaryDirectory(prefix="rlaf-mona-") as tmp:
        path = Path(tmp) / "formula.mona"
        path.write_text(program)
        best: float | None = None
        best_cpu: float | None = None
        for _ in range(runs):
            t0, c0 = time.perf_counter(), _children_cpu()
            try:
                proc = subprocess.run(["mona", "-q", "-u", str(path)], capture_output=True,
                                      timeout=timeout)
            except subprocess.TimeoutExpired:
                return None, None, f">{timeout:g}s"
            elapsed, cpu = time.perf_counter() - t0, _children_cpu() - c0
            if proc.returncode != 0:
                return None, None, f"mona exit {proc.returncode}"
            best = elapsed if best is None else min(best, elapsed)
            best_cpu = cpu if best_cpu is None else min(best_cpu, cpu)
    return best, best_cpu, ""


def _children_cpu() -> float:
    """CPU time (user + system) of the finished child processes so far."""
    use = resource.getrusage(resource.RUSAGE_CHILDREN)
    return use.ru_utime + use.ru_stime


def scale_row(family: str, ident: str, text: str, expected: int, runs: int,
              ref: Reference | None, mona_timeout: float, tsv: bool) -> ScaleRow:
    t0 = time.perf_counter()
    dfa = rlaf_spec.compile(text)
    first = time.perf_counter() - t0
    walls, cpus = [], []
    for _ in range(runs if first < 1.0 else 1):
        t0, c0 = time.perf_counter(), time.process_time()
        rlaf_spec.compile(text)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    edges = dfa.edge_count()
    json_s = json_cpu = None
    if edges <= JSON_MAX_EDGES:
        # Guards are memoised per DFA value: start from a cold table.
        from rlaf_spec import dfa as dfa_module

        for _ in range(JSON_RUNS):
            dfa_module._guards.cache_clear()
            t0, c0 = time.perf_counter(), time.process_time()
            dfa.to_json()
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            json_s = wall if json_s is None else min(json_s, wall)
            json_cpu = cpu if json_cpu is None else min(json_cpu, cpu)
        dfa_module._guards.cache_clear()
    mona_s, mona_cpu, note = (mona_alone(ref, text, mona_timeout) if ref is not None
                              else (None, None, "-"))
    return ScaleRow(family, ident, text, len(dfa.props), dfa.states, expected,
                    min(walls), min(cpus), edges, json_s, json_cpu,
                    mona_s, mona_cpu, note, tsv)


@dataclass
class Row:
    """One benchmarked formula (a spec row also carries its exclusive-letter DFA)."""

    family: str
    ident: str
    formula: str
    props: int
    states: int
    expected: int | None
    ours_s: float
    spec_states: int | None = None
    spec_s: float | None = None
    ref: ReferenceTiming | None = None
    ref_error: str | None = None
    timed_out: float | None = None  # ltlf2dfa's budget, when it ran out
    ours_json_s: float | None = None  # compile + every guard printed as DNF (to_json)

    @property
    def ratio(self) -> float | None:
        """ltlf2dfa's full to_dfa over ours (a lower bound when ltlf2dfa timed out)."""
        if self.ref is not None and self.ref.time_to_dfa_s is not None:
            return self.ref.time_to_dfa_s / self.ours_s
        if self.timed_out is not None:
            return self.timed_out / self.ours_s
        return None


def _spec_dfa(path: Path) -> rlaf_spec.DFA:
    return rlaf_spec.load_spec(path).dfa


def median_time(fn: Callable[[], object], runs: int) -> float:
    """Median wall time of ``fn()`` over ``runs`` calls, after one warm-up call."""
    fn()
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def json_time(text: str, dfa: rlaf_spec.DFA, max_edges: int = 20_000) -> float | None:
    """One run of compile + ``to_json()``: the DFA with every guard as a minimised DNF.

    ``compile`` keeps guards as decision diagrams; ltlf2dfa's ``to_dfa`` prints
    them, so this is the like-for-like figure.  Skipped (None) past
    ``max_edges`` edges (resp_8 has 65,792, resp_10 about a million).
    """
    edges = dfa.edge_count()
    if edges > max_edges:
        return None
    t0 = time.perf_counter()
    rlaf_spec.compile(text).to_json()
    return time.perf_counter() - t0


def quick_member(row: dict[str, str]) -> bool:
    """The small members of each family: ltlf2dfa finishes them in seconds."""
    import reference.ltlf as ltlf

    n_props = len(ltlf.atoms(ltlf.parse(row["formula"])))
    return int(row["min_states"]) <= 65 and n_props <= 8


def fmt_s(seconds: float | None) -> str:
    if seconds is None:
        return "-"
    if seconds < 1e-3:
        return f"{seconds * 1e6:.0f} us"
    if seconds < 1:
        return f"{seconds * 1e3:.1f} ms"
    return f"{seconds:.2f} s"


def ref_cells(row: Row, timeout: float) -> tuple[str, str, str]:
    """(to_dfa, MONA listing only, ratio) cells of a row."""
    if row.ref is None:
        if row.timed_out is not None:
            return f">{timeout:g}s", f">{timeout:g}s", f">{row.ratio:,.0f}x"
        return row.ref_error or "-", "-", "-"
    mona = fmt_s(row.ref.time_mona_s)
    if row.ref.time_to_dfa_s is None:
        full = f">{timeout:g}s" if row.timed_out is not None else (row.ref.to_dfa_error or "-")
        return full, mona, f">{row.ratio:,.0f}x" if row.ratio else "-"
    return fmt_s(row.ref.time_to_dfa_s), mona, f"{row.ratio:,.1f}x"


def run_reference(ref: Reference | None, row: Row, timeout: float) -> None:
    if ref is None:
        return
    try:
        row.ref = ref.time(row.formula)
        if row.ref.time_to_dfa_s is None and (row.ref.to_dfa_error or "").startswith("timeout"):
            row.timed_out = timeout
    except ReferenceFailure as exc:
        if exc.kind == "timeout":
            row.timed_out = timeout
        else:
            row.ref_error = f"{exc.kind}: {exc.message[:60]}"


def table(rows: list[Row], timeout: float) -> list[str]:
    specs = any(r.spec_s is not None for r in rows)
    if specs:
        out = ["| spec | props | states (full / exclusive) | ours, full alphabet | "
               "ours, spec (exclusive) | ltlf2dfa `to_dfa` | MONA listing only | ratio |",
               "|---|---:|---:|---:|---:|---:|---:|---:|"]
    else:
        out = ["| id | props | states | ours | ours + DNF guards | ltlf2dfa `to_dfa` | "
               "MONA listing only | ratio |",
               "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        full, mona, ratio = ref_cells(r, timeout)
        states = str(r.states)
        if r.expected is not None and r.expected != r.states:
            states += f" (expected {r.expected}!)"
        if specs:
            out.append(f"| {r.ident} | {r.props} | {states} / {r.spec_states} | "
                       f"{fmt_s(r.ours_s)} | {fmt_s(r.spec_s)} | {full} | {mona} | {ratio} |")
        else:
            out.append(f"| {r.ident} | {r.props} | {states} | {fmt_s(r.ours_s)} | "
                       f"{fmt_s(r.ours_json_s)} | {full} | {mona} | {ratio} |")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small members of each family only")
    ap.add_argument("--timeout", type=float, default=60.0, help="seconds per ltlf2dfa run")
    ap.add_argument("--runs", type=int, default=5,
                    help="timed runs of our compiler (median; the best in the scale section)")
    ap.add_argument("--no-reference", action="store_true", help="time our compiler only")
    ap.add_argument("--markdown", type=Path, help="also write the report to this file")
    ap.add_argument("--mona-timeout", type=float, default=30.0,
                    help="seconds per MONA run in the scale section")
    ap.add_argument("--scale-only", action="store_true",
                    help="only the scale section (issue 9 families and our own)")
    ap.add_argument("--fuzz", type=int, metavar="N",
                    help="instead: compile N generated formulas (every operator, nesting "
                         "up to 20,000 deep, repeat counts up to 1,000) and report outcomes")
    ap.add_argument("--json-digests", type=Path, metavar="FILE",
                    help="instead: write the SHA-256 of each DFA's to_json (a fixed set of "
                         "formulas, specs and fuzz formulas) to FILE, to compare checkouts")
    args = ap.parse_args()
    if args.fuzz:
        return fuzz(args.fuzz)
    if args.json_digests:
        return json_digests(args.json_digests)

    ref: Reference | None = None
    ref_note = ""
    if not args.no_reference:
        try:
            ref = Reference(timeout=args.timeout)
            ref.start()
        except ReferenceUnavailable as exc:
            ref, ref_note = None, f"ltlf2dfa not measured: {exc}"
            print(ref_note, file=sys.stderr)

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    with PUBLIC.open(newline="") as fh:
        public = list(csv.DictReader(fh, delimiter="\t"))
    if args.quick:
        public = [r for r in public if quick_member(r)]
    if args.scale_only:
        public = []

    rows: list[Row] = []
    for rec in public:
        text = rec["formula"]
        dfa = rlaf_spec.compile(text)
        row = Row(rec["family"], rec["id"], text, len(dfa.props), dfa.states,
                  int(rec["min_states"]),
                  median_time(partial(rlaf_spec.compile, text), args.runs))
        row.ours_json_s = json_time(text, dfa)
        run_reference(ref, row, args.timeout)
        log(f"{row.ident:10s} ours {fmt_s(row.ours_s):>10s}  "
            f"ltlf2dfa {ref_cells(row, args.timeout)}")
        rows.append(row)

    spec_rows: list[Row] = []
    for path in [] if args.scale_only else sorted((ROOT / "specs").glob("*.ltl")):
        spec = rlaf_spec.load_spec(path)
        text = str(spec.formula)
        full = rlaf_spec.compile(text, props=spec.props)
        row = Row("spec", spec.name, text, len(spec.props), full.states, None,
                  median_time(partial(rlaf_spec.compile, text, props=spec.props),
                              args.runs),
                  spec_states=spec.dfa.states,
                  spec_s=median_time(partial(_spec_dfa, path), args.runs))
        run_reference(ref, row, args.timeout)
        log(f"{row.ident:24s} ours {fmt_s(row.ours_s):>10s} (spec {fmt_s(row.spec_s)})  "
            f"ltlf2dfa {ref_cells(row, args.timeout)}")
        spec_rows.append(row)

    scale = [
        ("seq of 24 props", "seq(" + ", ".join(f"p{i}" for i in range(1, 25)) + ")", 25),
        ("F(a & X^10 b)", "F(a & " + "X " * 10 + "b)", 1025),
        ("six response obligations",
         " & ".join(f"G(a{i} -> F b{i})" for i in range(1, 7)), 65),
    ]
    scale_rows: list[Row] = []
    if args.scale_only:
        scale = []
    for label, text, expected in scale:
        dfa = rlaf_spec.compile(text)
        row = Row("scale", label, text, len(dfa.props), dfa.states, expected,
                  median_time(partial(rlaf_spec.compile, text), args.runs))
        run_reference(ref, row, args.timeout)
        log(f"{label:24s} ours {fmt_s(row.ours_s):>10s}  ltlf2dfa {ref_cells(row, args.timeout)}")
        scale_rows.append(row)

    with SCALE_TSV.open(newline="") as fh:
        scale_tsv = list(csv.DictReader(fh, delimiter="\t"))
    if args.quick:
        scale_tsv = [r for r in scale_tsv if int(r["min_states"]) <= 256]
    family_rows: list[ScaleRow] = []
    members = [(r["family"], r["id"], r["formula"], int(r["min_states"]), True) for r in scale_tsv]
    if not args.quick:
        members += [(f, i, t, e, False) for f, i, t, e in own_families()]
    for family, ident, text, expected, tsv in members:
        srow = scale_row(family, ident, text, expected, args.runs, ref, args.mona_timeout, tsv)
        log(f"{ident:14s} {srow.states:6d} states  compile {fmt_s(srow.compile_s):>9s} "
            f"(CPU {fmt_s(srow.compile_cpu)})  to_json {fmt_s(srow.json_s):>9s} "
            f"({srow.edges} edges)  MONA {fmt_s(srow.mona_s) if srow.mona_s else srow.mona_note}"
            f" (CPU {fmt_s(srow.mona_cpu)})")
        family_rows.append(srow)

    report = render(rows, spec_rows, scale_rows, args, ref, ref_note)
    report += render_scale(family_rows, args)
    print("\n".join(report))
    if args.markdown:
        args.markdown.write_text("\n".join(report) + "\n")
    wrong = [r for r in rows + scale_rows if r.expected is not None and r.expected != r.states]
    wrong_scale = [r for r in family_rows if r.states != r.expected]
    slow = [r for r in scale_rows if r.ours_s >= SCALE_LIMIT_S]
    return 1 if wrong or slow or wrong_scale else 0


def render(rows: list[Row], spec_rows: list[Row], scale_rows: list[Row],
           args: argparse.Namespace, ref: Reference | None, ref_note: str) -> list[str]:
    cmd = "benchmarks/compile_bench.py" + (" --quick" if args.quick else "") + \
        f" --timeout {args.timeout:g} --runs {args.runs}" + \
        (f" --mona-timeout {args.mona_timeout:g}" if args.mona_timeout != 30 else "") + \
        (" --scale-only" if args.scale_only else "") + \
        (" --no-reference" if args.no_reference else "")
    out = ["# Compile benchmark: rlaf_spec vs ltlf2dfa + MONA", "",
           f"Command: `.venv/bin/python {cmd}` (the Makefile's `make bench` runs it with the "
           "defaults).", "",
           f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python "
           f"{platform.python_version()}, {time.strftime('%Y-%m-%d')}, load average "
           f"{os.getloadavg()[0]:.1f} at the end (other jobs share the cores; small times "
           "are noisy). "
           + (f"Reference: ltlf2dfa {ref.info.get('ltlf2dfa')}, MONA at {ref.info.get('mona')}."
              if ref else ref_note), "",
           "Times: ours is the median of in-process `rlaf_spec.compile` calls after a warm-up "
           "(parse, construction, minimisation; guards kept as decision diagrams); "
           "`ours + DNF guards` is one run of `compile(...).to_json()`, which also prints "
           "every guard as a minimised DNF, like ltlf2dfa's DOT output (`-` past 20,000 "
           "edges); ltlf2dfa is one run of its "
           "full `to_dfa()` (MONA, then sympy simplifying every guard into its DOT output) "
           "and, separately, `to_dfa(mona_dfa_out=True)` (\"MONA listing only\": the MONA "
           "program written, MONA run and its listing read back, no guard simplification; "
           "it includes starting MONA through a shell), both timed inside a warm worker "
           "process, so the worker's start-up is excluded. Ratio = ltlf2dfa `to_dfa` / ours; "
           f"`>` marks a timeout ({args.timeout:g} s per run) and so a lower bound.", ""]
    families: dict[str, list[Row]] = {}
    for r in rows:
        families.setdefault(r.family, []).append(r)
    fam_median: dict[str, float] = {}
    for fam, members in families.items():
        out += [f"## Family `{fam}`", ""] + table(members, args.timeout) + [""]
        ratios = [r.ratio for r in members if r.ratio is not None]
        if ratios:
            fam_median[fam] = statistics.median(ratios)
    ratios = [r.ratio for r in rows if r.ratio is not None]
    out += ["## Summary", ""]
    if ratios:
        timeouts = sum(1 for r in rows if r.timed_out is not None)
        out.append(f"- Median ratio over the {len(ratios)} public formulas: "
                   f"**{statistics.median(ratios):,.1f}x** (ltlf2dfa's `to_dfa` time over ours; "
                   f"{timeouts} ltlf2dfa timeouts counted at the {args.timeout:g} s bound).")
        worst = min(fam_median, key=lambda f: fam_median[f])
        out.append(f"- Worst family (smallest median ratio): `{worst}`, median "
                   f"{fam_median[worst]:,.1f}x; per family: "
                   + ", ".join(f"`{f}` {m:,.1f}x" for f, m in fam_median.items()) + ".")
    if not rows:
        return out
    slowest = max(rows, key=lambda r: r.ours_s)
    out.append(f"- Our slowest public formula: `{slowest.ident}` ({slowest.states} states, "
               f"{fmt_s(slowest.ours_s)}).")
    wrong = [r for r in rows if r.expected is not None and r.expected != r.states]
    out.append("- State counts: " + ("all equal to the tsv's `min_states`." if not wrong else
               "MISMATCH on " + ", ".join(r.ident for r in wrong) + "."))
    out += ["", "## Shipped specs", "",
            "ltlf2dfa sees the spec's formula with the sugar expanded, over the full alphabet "
            "(it has no mutually exclusive letters); `ours full alphabet` compiles the same "
            "formula, `ours spec` is `load_spec(path).dfa` (parse the file, compile over the "
            "exclusive letters). The ratio compares the full-alphabet runs.", ""]
    out += table(spec_rows, args.timeout)
    out += ["", f"## Scale targets (ours must stay under {SCALE_LIMIT_S:g} s)", ""]
    out += table(scale_rows, args.timeout)
    out.append("")
    for r in scale_rows:
        verdict = "ok" if r.ours_s < SCALE_LIMIT_S and r.states == r.expected else "FAIL"
        out.append(f"- {r.ident}: {r.states} states (expected {r.expected}), "
                   f"{fmt_s(r.ours_s)}: {verdict}")
    return out


def render_scale(rows: list[ScaleRow], args: argparse.Namespace) -> list[str]:
    """The scale section: per family, compile / to_json / MONA alone, and the goals."""
    if not rows:
        return []
    out = ["", "## Scale families (issue 9): ours against MONA alone", "",
           f"`compile` is the best of {args.runs} in-process `rlaf_spec.compile` runs after a "
           "warm-up (one run past 1 s), as MONA's is its best of 3: "
           "the minimal DFA with its guards as decision diagrams, what `rlaf check` needs. "
           f"`to_json` is the best of {JSON_RUNS} runs of `dfa.to_json()` on that DFA, each from a "
           "cold guard table (every "
           f"edge's guard printed as a minimised DNF; `-` past {JSON_MAX_EDGES:,} edges). "
           "`MONA` is MONA alone on ltlf2dfa's MSO encoding of the formula (`mona -q -u FILE`, "
           f"best of 3, process start included, {args.mona_timeout:g} s per run). "
           + "`wall` and `CPU` are the same runs timed by the clock and by the CPU time "
           "(ours: this process's; MONA: its process's user + system time, from "
           "`getrusage`, best of 3): when other jobs share the cores, wall times stretch "
           "with the load and the CPU times are the stable comparison. "
           + "Ratio = our "
           f"compile / MONA (goal: at most {MONA_RATIO_GOAL:g}). Families above the line come "
           "from `ltlf_scale.tsv`; `+` families and the others below are ours (12-20 props, "
           "state counts in closed form).", ""]
    out += ["| family | id | props | states | compile wall | compile CPU | to_json wall | "
            "to_json CPU | edges | edges/s (CPU) | MONA wall | MONA CPU | ratio wall | ratio CPU |",
            "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]

    def fmt_ratio(x: float | None) -> str:
        if x is None:
            return "-"
        return f"{x:.2f}x" if x >= 0.01 else f"{x:.1e}x"

    for r in rows:
        states = str(r.states) + ("" if r.states == r.expected else f" (expected {r.expected}!)")
        rate = f"{r.edges / r.json_cpu:,.0f}" if r.json_cpu else "-"
        mona = fmt_s(r.mona_s) if r.mona_s else (r.mona_note or "-")
        cpu_cell = fmt_s(r.mona_cpu) if r.mona_cpu else (r.mona_note or "-")
        out.append(f"| {r.family} | {r.ident} | {r.props} | {states} | {fmt_s(r.compile_s)} | "
                   f"{fmt_s(r.compile_cpu)} | {fmt_s(r.json_s)} | {fmt_s(r.json_cpu)} | "
                   f"{r.edges:,} | {rate} | {mona} | {cpu_cell} | {fmt_ratio(r.ratio)} | "
                   f"{fmt_ratio(r.cpu_ratio)} |")
    tsv = [r for r in rows if r.tsv]
    out += ["", "### Goals", "", "Each goal is checked on wall times and on CPU times.", ""]
    measured = [r for r in tsv if r.ratio is not None]

    def verdict(bad: list[str]) -> str:
        return "**met**" if not bad else "**not met** on " + ", ".join(bad)

    over = [f"`{r.ident}` ({r.ratio:.1f}x)" for r in measured
            if r.ratio is not None and r.ratio > MONA_RATIO_GOAL]
    over_cpu = [f"`{r.ident}` ({r.cpu_ratio:.1f}x)" for r in measured
                if r.cpu_ratio is not None and r.cpu_ratio > MONA_RATIO_GOAL]
    out.append(f"- Compile at most {MONA_RATIO_GOAL:g}x MONA alone on every formula of "
               f"`ltlf_scale.tsv` where MONA finished ({len(measured)} of {len(tsv)}): "
               f"wall {verdict(over)}; CPU {verdict(over_cpu)}.")
    quick = [r for r in measured if r.mona_s is not None and r.mona_s < 1.0]
    ours_total = sum(r.compile_s for r in quick)
    mona_total = sum(r.mona_s or 0.0 for r in quick)
    ours_cpu = sum(r.compile_cpu for r in quick)
    mona_cpu = sum(r.mona_cpu or 0.0 for r in quick)
    out.append(f"- Faster than MONA in total over the {len(quick)} formulas where MONA needs "
               f"under 1 s: wall ours {fmt_s(ours_total)}, MONA {fmt_s(mona_total)}: "
               + ("**met**" if ours_total < mona_total else "**not met**")
               + f"; CPU ours {fmt_s(ours_cpu)}, MONA {fmt_s(mona_cpu)}: "
               + ("**met**." if ours_cpu < mona_cpu else "**not met**."))
    big = [r for r in rows if r.json_s and r.json_cpu and r.edges >= 50_000]
    slow_json = [f"`{r.ident}`" for r in big if r.edges / (r.json_s or 1) < EDGES_PER_S_GOAL]
    slow_cpu = [f"`{r.ident}`" for r in big if r.edges / (r.json_cpu or 1) < EDGES_PER_S_GOAL]
    out.append(f"- `to_json()` at least {EDGES_PER_S_GOAL:,} edges/s on the DFAs with 50,000 "
               "edges or more (CPU: "
               + ", ".join(f"`{r.ident}` {r.edges / (r.json_cpu or 1):,.0f}/s" for r in big)
               + "): "
               f"wall {verdict(slow_json)}; CPU {verdict(slow_cpu)}.")
    for ident in ("all_12", "fconj_12"):
        hit = [r for r in rows if r.ident == ident]
        if hit:
            out.append(f"- `{ident}` compiles in under 1 s: wall {fmt_s(hit[0].compile_s)}, "
                       f"CPU {fmt_s(hit[0].compile_cpu)}: "
                       + ("**met**." if hit[0].compile_s < 1.0 else "**not met**."))
    wrong = [r for r in rows if r.states != r.expected]
    out.append("- State counts: " + ("all minimal (equal to the tsv / closed form)." if not wrong
                                     else "MISMATCH on " + ", ".join(r.ident for r in wrong) + "."))
    return out


# -- fuzzing (--fuzz N): every operator, deep nesting, big repeat counts -------------

_PROPS = ["a", "b", "c", "d"]
_UNARY = ["!", "X ", "WX ", "F ", "G "]
_BINARY = [" & ", " | ", " -> ", " <-> ", " U ", " R ", " W "]


def _event(r: random.Random) -> str:
    p = r.choice(_PROPS)
    if r.random() < 0.7:
        return p
    return f"!{p}" if r.random() < 0.5 else f"({p} & {r.choice(_PROPS)})"


def _pattern(r: random.Random, depth: int) -> str:
    if depth <= 0 or r.random() < 0.4:
        return _event(r)
    k = r.random()
    items = ", ".join(_pattern(r, depth - 1) for _ in range(r.randint(1, 4)))
    if k < 0.4:
        return f"seq({items})"
    if k < 0.8:
        return f"all({items})"
    return f"repeat({r.randint(1, 5)}, {_pattern(r, depth - 1)})"


def _base(r: random.Random, depth: int) -> str:
    if depth <= 0:
        return r.choice(_PROPS + ["true", "false", "last"])
    k = r.random()
    if k < 0.2:
        return _pattern(r, 2)
    if k < 0.5:
        return r.choice(_UNARY) + "(" + _base(r, depth - 1) + ")"
    return "(" + _base(r, depth - 1) + r.choice(_BINARY) + _base(r, depth - 1) + ")"


def _loguniform(r: random.Random, hi: int) -> int:
    return int(math.exp(r.uniform(0, math.log(hi))))


def _wrapped(r: random.Random, f: str, itemable: bool) -> str:
    """``f`` wrapped n times (n log-uniform up to 20,000) in operators or patterns."""
    pre: list[str] = []
    post: list[str] = []
    for _ in range(_loguniform(r, 20_000)):
        k = r.random()
        if itemable and k < 0.1:
            f = "".join(pre) + f + "".join(reversed(post))
            pre, post = [], []
            c = r.random()
            if c < 0.4:
                f = f"seq({f}, {_event(r)})" if r.random() < 0.5 else f"seq({_event(r)}, {f})"
            elif c < 0.7:
                f = f"all({_event(r)}, {f})"
            else:
                count = _loguniform(r, 1000) if r.random() < 0.3 else r.randint(1, 4)
                f = f"repeat({count}, {f})"
            continue
        itemable = False
        if k < 0.6:
            pre.append(r.choice(_UNARY) + "(")
            post.append(")")
        elif r.random() < 0.5:
            pre.append("(" + r.choice(_PROPS) + r.choice(_BINARY))
            post.append(")")
        else:
            pre.append("(")
            post.append(r.choice(_BINARY) + r.choice(_PROPS) + ")")
    return "".join(pre) + f + "".join(reversed(post))


def fuzz_formula(seed: int) -> str:
    """Formula number ``seed`` of the fuzz run (a text, deterministic in ``seed``)."""
    r = random.Random(seed)
    if r.random() < 0.5:
        return _wrapped(r, _pattern(r, 3), True)
    return _wrapped(r, _base(r, 4), False) if r.random() < 0.7 else _base(r, 6)


def fuzz(n: int) -> int:
    """Compile (and, up to 20,000 edges, serialise) ``n`` fuzz formulas under the defaults.

    Prints the outcomes, CPU and wall times and the peak memory; returns 1 if
    any formula raised anything but a :class:`rlaf_spec.SpecError`.
    """
    outcomes: dict[str, int] = {}
    cpu: list[float] = []
    slow: list[tuple[float, float, str, str]] = []
    bad: list[str] = []
    start = time.perf_counter()
    for seed in range(n):
        text = fuzz_formula(seed)
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            dfa = rlaf_spec.compile(text)
            if dfa.edge_count() <= 20_000:
                dfa.to_json()
            kind = "dfa"
        except rlaf_spec.StateLimitError:
            kind = "state-limit error"
        except rlaf_spec.SpecError:
            kind = "spec error"
        except Exception as exc:  # noqa: BLE001 - what the fuzzing looks for
            kind = type(exc).__name__
            bad.append(f"seed {seed}: {kind}: {text[:120]}")
        wall, used = time.perf_counter() - t0, time.process_time() - c0
        outcomes[kind] = outcomes.get(kind, 0) + 1
        cpu.append(used)
        if used > 5 or wall > 5:
            slow.append((used, wall, kind, f"seed {seed}: {text[:100]}"))
    cpu.sort()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"fuzz: {n} formulas in {time.perf_counter() - start:.0f} s (load average "
          f"{os.getloadavg()[0]:.1f}); outcomes {outcomes}")
    print(f"CPU time per formula: median {fmt_s(cpu[n // 2])}, p99 {fmt_s(cpu[int(n * 0.99)])}, "
          f"max {fmt_s(cpu[-1])}; over 5 s of CPU: {sum(1 for s in slow if s[0] > 5)}, "
          f"over 5 s of wall time: {sum(1 for s in slow if s[1] > 5)}; peak RSS {peak:.0f} MB")
    for used, wall, kind, what in sorted(slow, reverse=True)[:10]:
        print(f"  slow: CPU {used:.1f} s, wall {wall:.1f} s, {kind}: {what}")
    for line in bad:
        print("  FAILED", line)
    return 1 if bad else 0



# -- JSON digests (--json-digests FILE): is a serialiser change byte-identical? ------

JSON_DIGEST_MAX_EDGES = 300_000


def _digest_members() -> list[tuple[str, Callable[[], rlaf_spec.DFA]]]:
    """(id, how to build the DFA) for the DFAs whose JSON ``--json-digests`` hashes."""
    members: list[tuple[str, Callable[[], rlaf_spec.DFA]]] = []
    for tsv in (PUBLIC, SCALE_TSV):
        with tsv.open(newline="") as fh:
            members += [(r["id"], partial(rlaf_spec.compile, r["formula"]))
                        for r in csv.DictReader(fh, delimiter="\t")]
    members += [(ident, partial(rlaf_spec.compile, text)) for _, ident, text, _ in own_families()]
    for path in sorted((ROOT / "specs").glob("*.ltl")):
        members.append((f"spec {path.stem}", partial(_spec_dfa, path)))
    members += [(f"fuzz {seed}", partial(rlaf_spec.compile, fuzz_formula(seed), max_states=5000))
                for seed in range(400)]
    members += [(f"fuzz {seed} exclusive", partial(
        rlaf_spec.compile, fuzz_formula(seed), props=_PROPS + ["e"], max_states=5000,
        exclusive=[_PROPS[:2] if seed % 2 else _PROPS[2:]])) for seed in range(1000, 1100)]
    return members


def json_digests(out: Path) -> int:
    """Write ``{id: SHA-256 of json.dumps(to_json(), sort_keys=True)}`` for the digest set.

    DFAs past 300,000 edges and formulas the compiler refuses are left out
    (the same ones on any checkout).
    """
    from rlaf_spec import dfa as dfa_module

    digests = {}
    for ident, build in _digest_members():
        try:
            dfa = build()
        except rlaf_spec.SpecError:
            continue
        if dfa.edge_count() > JSON_DIGEST_MAX_EDGES:
            continue
        text = json.dumps(dfa.to_json(), sort_keys=True)
        dfa_module._guards.cache_clear()  # the tables of the large DFAs are big
        digests[ident] = hashlib.sha256(text.encode()).hexdigest()
    out.write_text(json.dumps(digests, indent=0, sort_keys=True) + "\n")
    print(f"{len(digests)} DFAs' JSON digests written to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
