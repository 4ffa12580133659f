"""Tests of the statistics, curves, report, plots and reproduction of a comparison
(rlaf_learn.experiments.stats, curves, report, plots, reproduce).

The statistics are checked against brute force (the exact Mann-Whitney
distribution by enumerating every split) and closed forms; the aggregation
on synthetic run folders installed in the layout of rlaf_learn.experiments.compare.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rlaf_learn.experiments.backends import JobOutcome
from rlaf_learn.experiments.compare import install
from rlaf_learn.experiments.curves import binned, curves, load_runs, optimum, run_metrics
from rlaf_learn.experiments.grid import Job
from rlaf_learn.experiments.plots import method_colour
from rlaf_learn.experiments.report import rank_methods, summarise, write_report, write_summary_csv
from rlaf_learn.experiments.reproduce import (
    BEGIN,
    END,
    Claim,
    Study,
    judge_outperform,
    results_section,
    write_results,
)
from rlaf_learn.experiments.stats import band, holm, mann_whitney_u, t_interval, t_quantile
from rlaf_learn.experiments.train import TrainConfig
from rlaf_learn.methods import METHODS


def brute_force_u_p(a: list[float], b: list[float]) -> float:
    """Two-sided exact p of U by enumerating every way to split the pooled values."""
    pooled = a + b
    n1 = len(a)

    def u(xs: list[float], ys: list[float]) -> float:
        return sum((x > y) + 0.5 * (x == y) for x in xs for y in ys)

    observed = u(a, b)
    mu = n1 * len(b) / 2
    us = []
    for idx in itertools.combinations(range(len(pooled)), n1):
        xs = [pooled[i] for i in idx]
        ys = [pooled[i] for i in range(len(pooled)) if i not in idx]
        us.append(u(xs, ys))
    extreme = sum(abs(x - mu) >= abs(observed - mu) - 1e-9 for x in us)
    return extreme / len(us)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 10_000), min_size=2, max_size=12, unique=True),
       st.integers(1, 6))
def test_mann_whitney_exact_matches_enumeration(values: list[int], n1: int) -> None:
    n1 = min(n1, len(values) - 1)
    a = [float(v) for v in values[:n1]]
    b = [float(v) for v in values[n1:]]
    u, p = mann_whitney_u(a, b)
    assert u == sum(x > y for x in a for y in b)
    assert p == pytest.approx(brute_force_u_p(a, b))


def test_mann_whitney_ties_and_large_samples_use_the_normal_approximation() -> None:
    a, b = [1.0, 1.0, 2.0, 3.0, 3.0], [2.0, 3.0, 4.0, 4.0, 5.0]
    _, p = mann_whitney_u(a, b)
    assert abs(p - brute_force_u_p(a, b)) < 0.05  # the approximation is close here
    assert mann_whitney_u([2.0] * 4, [2.0] * 4)[1] == 1.0
    rng = np.random.default_rng(0)
    x, y = rng.normal(0, 1, 30), rng.normal(1.5, 1, 30)
    assert mann_whitney_u(list(x), list(y))[1] < 1e-4
    same = mann_whitney_u(list(x[:15]), list(x[15:]))[1]
    assert 0.05 < same <= 1.0
    assert mann_whitney_u([1, 2, 3, 4, 5], [6, 7, 8, 9, 10])[1] == pytest.approx(2 / 252)


def test_holm_is_monotone_and_bounded() -> None:
    assert holm([0.01, 0.04, 0.03]) == [0.03, 0.06, 0.06]
    assert holm([0.5, 0.9]) == [1.0, 1.0]
    assert holm([]) == []


def test_t_interval_matches_the_closed_form() -> None:
    assert t_quantile(1) == 12.706 and t_quantile(30) == 2.042
    assert t_quantile(200) == pytest.approx(1.9719, abs=2e-3)
    m, lo, hi = t_interval([1.0, 2.0, 3.0, 4.0])
    half = 3.182 * np.std([1, 2, 3, 4], ddof=1) / 2
    assert (m, lo, hi) == pytest.approx((2.5, 2.5 - half, 2.5 + half))
    assert t_interval([5.0]) == (5.0, 5.0, 5.0)
    assert all(math.isnan(v) for v in t_interval([math.nan]))
    mean, lo_b, hi_b = band(np.array([[0.0, 1.0], [2.0, 1.0]]))
    assert list(mean) == [1.0, 1.0] and hi_b[1] == lo_b[1] == 1.0


def test_binned_means_fill_forward_and_back() -> None:
    edges = np.array([0.0, 10, 20, 30, 40])
    x = np.array([12.0, 14, 31])
    y = np.array([1.0, 3, 10])
    assert list(binned(x, y, edges)) == [2.0, 2.0, 2.0, 10.0]


def fake_run(out: Path, env: str, method: str, seed: int, level: float,
             budget: int = 1000, solved_at: int | None = 400) -> None:
    """Write a finished run folder: returns rise to ``level``, greedy success at ``solved_at``."""
    job = Job(TrainConfig(env, method, seed=seed, steps=budget))
    steps = np.arange(50, budget + 1, 50)
    ret = level * np.minimum(1.0, steps / 500) + 0.01 * seed
    metrics = "env_steps,episode,length,success,true_return\n" + "".join(
        f"{s},{i + 1},{30 - i % 3},{int(r > 0)},{r:.4f}\n"
        for i, (s, r) in enumerate(zip(steps, ret, strict=True)))
    ev = [(s, 1.0 if solved_at is not None and s >= solved_at else 0.0)
          for s in range(100, budget + 1, 100)]
    evals = "env_steps,wall_s,success_rate,mean_length,mean_true_return,round_end\n" + "".join(
        f"{s},0.1,{v},25,1,0\n" for s, v in ev)
    summary = {"success_rate": ev[-1][1], "mean_length": 25.0 + seed, "optimal_steps": 23,
               "mean_true_return": level, "env_steps": budget, "wall_s": 1.0 + seed}
    install(out, JobOutcome(job, True, {
        "summary.json": json.dumps(summary).encode(), "metrics.csv": metrics.encode(),
        "eval.csv": evals.encode(), "config.json": json.dumps({"steps": budget}).encode()}))


def test_run_metrics_of_a_synthetic_run(tmp_path: Path) -> None:
    fake_run(tmp_path, "rlaf/IronSword-v0", "known", 0, level=10.0)
    fake_run(tmp_path, "rlaf/IronSword-v0", "rm", 0, level=10.0, solved_at=None)
    runs = load_runs(tmp_path)
    assert [r.method for r in runs] == ["known", "rm"]
    assert runs[0].budget == 1000 and (runs[0].env, runs[0].seed) == ("rlaf/IronSword-v0", 0)
    m = run_metrics(runs[0])
    assert m["steps_to_95"] == 400 and m["reached_95"] == 1.0
    assert m["auc_success"] == pytest.approx(0.6, abs=0.02)  # solved from 40% of the budget
    assert m["length_ratio"] == pytest.approx(25 / 23)
    assert 6.0 < m["auc_reward"] < 8.0  # linear rise to 10 over half the budget
    early = replace(runs[0], summary={**runs[0].summary, "env_steps": 500,
                                       "mean_true_return": 20.0})
    c = curves(early, 1000)
    assert (c.reward_per_steps[c.steps > 500] == 20.0).all()
    assert (c.reward_per_steps[c.steps < 500] < 20.0).all()
    m2 = run_metrics(runs[1])
    assert m2["steps_to_95"] == 1000 and m2["reached_95"] == 0.0 and m2["auc_success"] == 0.0


def test_summary_ranking_and_report(tmp_path: Path) -> None:
    env = "rlaf/IronSword-v0"
    for seed in range(5):
        fake_run(tmp_path, env, "static", seed, level=10.0)
        fake_run(tmp_path, env, "dynamic", seed, level=10.0)  # tied with static
        fake_run(tmp_path, env, "known", seed, level=5.0, solved_at=800)
    rows = summarise(load_runs(tmp_path))  # no grid.json: folder order
    assert [r.method for r in rows] == ["dynamic", "known", "static"]
    assert rows[1].metrics["steps_to_95"].mean == 800 and rows[0].reached_95 == 5
    cmp = rank_methods(rows)[env]
    assert cmp.best == "dynamic"  # tied with static: the first listed
    assert cmp.significant == ("known",)
    path = write_summary_csv(rows, tmp_path / "summary.csv")
    with open(path) as f:
        table = list(csv.DictReader(f))
    assert [t["method"] for t in table] == ["dynamic", "known", "static"]
    assert float(table[1]["final_success"]) == 1.0 and table[0]["optimal_steps"] == "23"
    report = write_report(tmp_path, plots=False).read_text()
    assert "significantly ahead of `known`, but not of `static`" in report
    assert "Mann-Whitney U" in report and "| `known` | 5 |" in report


def test_plots_are_written_as_png_and_svg(tmp_path: Path) -> None:
    for seed in range(2):
        fake_run(tmp_path, "rlaf/IronSword-v0", "static", seed, level=10.0)
        fake_run(tmp_path, "rlaf/IronSword-v0", "crm", seed, level=8.0)
    report = write_report(tmp_path).read_text()
    folder = tmp_path / "plots" / "rlaf_IronSword-v0"
    for stem in ("reward_per_episode", "steps_per_episode", "reward_per_steps", "success",
                 "overview"):
        for ext in ("png", "svg"):
            assert (folder / f"{stem}.{ext}").stat().st_size > 1000
    assert "plots/rlaf_IronSword-v0/overview.png" in report


def test_every_method_has_its_own_colour() -> None:
    colours = [method_colour(m) for m in METHODS]
    assert len(set(colours)) == min(len(colours), 10)  # the palette has ten
    assert method_colour("a-method-not-yet-registered").startswith("#")


def test_runs_of_an_older_layout_are_read_from_their_config(tmp_path: Path) -> None:
    folder = tmp_path / "rlaf_IronSword-v0" / "rm" / "seed3"
    folder.mkdir(parents=True)
    (folder / "job.json").write_text(json.dumps({"env": "rlaf/IronSword-v0", "method": "rm",
                                                 "seed": 3, "steps": 500, "extra": []}))
    (folder / "summary.json").write_text(json.dumps({"success_rate": 1.0, "env_steps": 500}))
    (run,) = load_runs(tmp_path)
    assert (run.env, run.method, run.seed, run.budget) == ("rlaf/IronSword-v0", "rm", 3, 500)


def test_optimum_is_the_solver_s() -> None:
    from rlaf_learn.tasks.solve import solve

    steps, ret = optimum("rlaf/IronSword-v0") or (0, 0.0)
    assert steps == solve("rlaf/IronSword-v0") == 23
    assert ret == pytest.approx(3 * 5 + 9 - 0.1 * 23)  # five subgoals, the goal, 23 steps
    assert optimum("rlaf/IronSwordContinuous-v0") is None


def test_reproduce_judges_the_claim_and_keeps_other_sections(tmp_path: Path) -> None:
    env, other = "rlaf/IronSword-v0", "rlaf/DungeonQuest-v0"
    for seed in range(5):
        fake_run(tmp_path, env, "static", seed, level=10.0)
        fake_run(tmp_path, env, "known", seed, level=5.0)
        fake_run(tmp_path, env, "crm", seed, level=12.0)
        fake_run(tmp_path, other, "static", seed, level=10.0)
        fake_run(tmp_path, other, "known", seed, level=5.0)
        fake_run(tmp_path, other, "crm", seed, level=5.0)
    rows = summarise(load_runs(tmp_path))
    claim = Claim("static beats the baselines", ("static",), ("known", "crm"))
    v = judge_outperform(rows, claim)
    assert v.per_env[env][0] == "partly" and "1/2 significantly worse" in v.per_env[env][1]
    assert v.per_env[other][0] == "holds" and v.overall == "partly"
    assert judge_outperform([r for r in rows if r.env == other], claim).overall == "holds"
    doc = tmp_path / "results.md"
    doc.write_text("# Results\n\nThe train helper's table.\n\n<!-- rlaf reproduce: begin "
                   "(written by an older version) -->\nzeroth\n<!-- rlaf reproduce: end -->\n")
    write_results(doc, f"{BEGIN}\nfirst\n{END}\n")
    write_results(doc, f"{BEGIN}\nsecond\n{END}\n")
    text = doc.read_text()
    assert "The train helper's table." in text and "second" in text and "first" not in text
    assert "zeroth" not in text and "older version" not in text
    assert text.count(BEGIN) == 1


def test_a_study_reports_its_finished_runs_of_its_own_config(tmp_path: Path) -> None:
    env = "rlaf/IronSword-v0"
    study = Study("toy", "Toy study", (env,), ("static", "known"),
                  Claim("static beats known", ("static",), ("known",)), seeds=5, steps=1000)
    jobs = study.jobs()
    assert len(jobs) == 10 and {j.config.steps for j in jobs} == {1000}
    assert study.command("runs") == ("rlaf compare --env rlaf/IronSword-v0 --methods "
                                     "static,known --seeds 5 --steps 1000 --out runs/toy")
    out = tmp_path / "runs"
    for seed in range(5):
        fake_run(out / "toy", env, "static", seed, level=10.0)
        fake_run(out / "toy", env, "known", seed, level=5.0, budget=1000 if seed else 900)
    text = results_section([study], out, tmp_path / "figures", tmp_path, "make reproduce")
    assert "**Verdict: holds.**" in text
    assert "9 of 10 runs finished" in text and "1 finished with other settings" in text
    assert (tmp_path / "figures" / "toy-rlaf_IronSword-v0.png").stat().st_size > 1000


def test_the_horizons_end_where_the_fastest_method_has_converged(tmp_path: Path) -> None:
    from rlaf_learn.experiments.curves import horizon, reward_horizon

    env = "rlaf/IronSword-v0"
    for seed in range(3):  # returns rise to their level at 500 env steps for every run
        fake_run(tmp_path, env, "crm", seed, level=10.0, solved_at=300)
        fake_run(tmp_path, env, "static", seed, level=10.0, solved_at=700)
    runs = load_runs(tmp_path)
    assert horizon(runs, 1000) == 300  # crm's latest seed reaches the criterion at 300
    assert 450 <= reward_horizon(runs, 1000) <= 520
    # Over a horizon shorter than the run, later episodes lend nothing to the curve.
    early = curves(runs[0], 40)
    assert np.isnan(early.reward_per_steps).all()
