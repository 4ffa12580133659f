"""The transfer study's verdict: each transfer method against its method without transfer.

Reads the rows of a comparison (:func:`~rlaf_learn.experiments.report.summarise`
over its runs) that hold transfer methods and their RLAF methods, and, per
student env, tests every pair ``(X-pref, X)`` and ``(X-pref-plan, X)`` on the
headline figure, env steps to >= 95% greedy success at <= 1.1x the optimal
length: two-sided Mann-Whitney U on the per-seed values, Holm-corrected over
the pairs of that env (the tests of :mod:`~rlaf_learn.experiments.stats`, as
the comparison report makes them). :func:`transfer_markdown` is the table of
docs/results.md's "Transfer" section; the paper's claim is judged per family:
transfer is worth having when ``X-pref-plan`` needs significantly fewer env
steps than ``X`` on at least three of the four students (issue 13).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from rlaf_learn.experiments.report import HEADLINE, Row, steps_text
from rlaf_learn.experiments.stats import holm, mann_whitney_u

__all__ = ["FAMILIES", "PairTest", "transfer_markdown", "transfer_tests"]

#: The RLAF methods that have transfer variants (``X-pref``, ``X-pref-plan``).
FAMILIES = ("static", "dynamic", "online")


@dataclass(frozen=True)
class PairTest:
    """A transfer method against the same method without transfer, on one env."""

    env: str
    method: str
    base: str
    ratio: float
    """Mean env steps to the criterion of ``method`` over that of ``base``."""
    p: float
    p_holm: float
    """Holm-adjusted over the pairs of the env."""
    alpha: float = 0.05

    @property
    def verdict(self) -> str:
        """``fewer`` / ``more`` (significant, after Holm) or ``n.s.``."""
        if not self.p_holm < self.alpha:
            return "n.s."
        return "fewer" if self.ratio < 1 else "more"


def transfer_tests(rows: Sequence[Row], alpha: float = 0.05) -> list[PairTest]:
    """Every (transfer method, its method) pair present in ``rows``, per env in row order.

    >>> from rlaf_learn.experiments.stats import interval
    >>> def row(m, xs):
    ...     return Row("e", m, tuple(range(len(xs))), 10**6, 0, 0, 10,
    ...                {HEADLINE: interval(xs)}, len(xs), {HEADLINE: tuple(xs)})
    >>> [t] = transfer_tests([row("online", [9, 10, 11, 12, 13]),
    ...                       row("online-pref-plan", [1, 2, 3, 4, 5])])
    >>> t.method, t.base, round(t.ratio, 3), t.verdict
    ('online-pref-plan', 'online', 0.273, 'fewer')
    """
    out: list[PairTest] = []
    for env in dict.fromkeys(r.env for r in rows):
        got = {r.method: r for r in rows if r.env == env}
        pairs = [(f"{b}{suffix}", b) for b in FAMILIES for suffix in ("-pref-plan", "-pref")
                 if b in got and f"{b}{suffix}" in got]
        raw = [mann_whitney_u(got[m].per_seed[HEADLINE], got[b].per_seed[HEADLINE])[1]
               for m, b in pairs]
        for (m, b), p, adj in zip(pairs, raw, holm(raw), strict=True):
            base = got[b].metrics[HEADLINE].mean
            ratio = got[m].metrics[HEADLINE].mean / base if base else math.nan
            out.append(PairTest(env, m, b, ratio, p, adj, alpha))
    return out


def _p(p: float) -> str:
    return "< 0.001" if p < 0.001 else f"{p:.3f}"


def transfer_markdown(rows: Sequence[Row], alpha: float = 0.05) -> list[str]:
    """Per env a table (each method's env steps to the criterion with its 95% interval;
    each transfer method's ratio to its method and Holm-adjusted p), then the verdict per
    family on the ``-plan`` claim."""
    tests = transfer_tests(rows, alpha)
    lines: list[str] = []
    for env in dict.fromkeys(r.env for r in rows):
        got = {r.method: r for r in rows if r.env == env}
        mine = {t.method: t for t in tests if t.env == env}
        order = [m for b in FAMILIES for m in (b, f"{b}-pref", f"{b}-pref-plan") if m in got]
        if not mine:
            continue
        lines += [f"#### `{env}`", "",
                  "| method | seeds | env steps to 95% | vs no transfer | p (Holm) | verdict |",
                  "|---|---|---|---|---|---|"]
        for m in order:
            t = mine.get(m)
            tail = (f"{t.ratio:.2f}x | {_p(t.p_holm)} | {t.verdict}" if t else "- | - | -")
            lines.append(f"| `{m}` | {len(got[m].seeds)} | {steps_text(got[m], True)} | {tail} |")
        lines.append("")
    envs = list(dict.fromkeys(t.env for t in tests))
    lines += ["| family | `-pref-plan` significantly fewer env steps | significantly more "
              "| `-pref` significantly fewer | significantly more |",
              "|---|---|---|---|---|"]
    for b in FAMILIES:
        def count(suffix: str, verdict: str, b: str = b) -> str:
            ts = [t for t in tests if t.method == f"{b}{suffix}"]
            if not ts:
                return "-"
            return f"{sum(t.verdict == verdict for t in ts)}/{len(ts)}"
        if any(t.base == b for t in tests):
            lines.append(f"| `{b}` | {count('-pref-plan', 'fewer')} | "
                         f"{count('-pref-plan', 'more')} | {count('-pref', 'fewer')} | "
                         f"{count('-pref', 'more')} |")
    lines += ["", f"(of the {len(envs)} student envs with runs of both; two-sided Mann-Whitney "
              f"U, Holm over the pairs of each env, level {alpha})", ""]
    return lines
