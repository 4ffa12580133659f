"""How well the neural route's learned potential knows the distance to the next subgoal.

``static`` on the neural route fits an MLP potential to the DFA's preferences over
coverage segments (rlaf_learn.feedback.potential_model); this fits it as a run
would (seed 0, the run's settings) and compares the distance it learned, read back
from the potential, with the env's own (``ContinuousGridWorld.obs_distances``) on
a grid of positions, for each DFA state that has a next subgoal: the mean absolute
error in env steps, the learned distance at the true subgoal, where each has its
minimum, and the *trapped share*: the share of the grid's free points from which
steepest descent on the learned distance (moves to one of the eight neighbouring
grid points) ends at a local minimum more than one step from the subgoal, where
a policy that follows the potential would stop (0 for the env's own distance).

    python benchmarks/potential_fit.py --env rlaf/DungeonQuestContinuous-v0
    python benchmarks/potential_fit.py --env rlaf/IronSwordContinuous-v0 --segments 500 \\
        --segment-length 30

``--run DIR`` reads the potential of a ``static`` or ``dynamic`` run from its
checkpoint instead (the last fit of a finished or interrupted run):

    python benchmarks/potential_fit.py --run runs/bbc-dynamic

``--line X0,Y0,X1,Y1 --state Q`` prints the learned and the true distance at 11
points of a straight line instead (where a greedy policy stopped, towards its
subgoal, say):

    python benchmarks/potential_fit.py --run runs/bbc-dynamic --state 0 \\
        --line 0.11,0.71,0.6,0.45

The observations are positions: the four continuous grid worlds.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from rlaf_learn.experiments.checkpoint import load_checkpoint
from rlaf_learn.experiments.config import TrainConfig, resolve
from rlaf_learn.experiments.neural import NeuralRun
from rlaf_learn.experiments.run_folder import read_run_config
from rlaf_learn.feedback.potential_model import steps_potential
from rlaf_learn.methods.rlaf import StaticSettings
from rlaf_spec.analysis import distances


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="rlaf/IronSwordContinuous-v0")
    ap.add_argument("--segments", type=int, default=None)
    ap.add_argument("--segment-length", type=int, default=None)
    ap.add_argument("--per-cell", type=int, default=4, help="grid points per cell and axis")
    ap.add_argument("--run", type=Path, default=None,
                    help="a static or dynamic run folder: its checkpoint's potential")
    ap.add_argument("--line", default=None, metavar="X0,Y0,X1,Y1",
                    help="the distances along this line instead of the grid (with --state)")
    ap.add_argument("--state", type=int, default=0, help="the DFA state of --line")
    a = ap.parse_args()
    if a.run is not None:
        config = read_run_config(a.run, "")
        run = NeuralRun(config)
        run.load(load_checkpoint(a.run))
        learner = run.learner
        if learner is None or learner.fit is None:
            raise SystemExit(f"{a.run} is not a static or dynamic run with a fitted potential")
        fit = learner.fit
        print(f"{config.env}: {config.method} at {run.env_steps} env steps, "
              f"{learner.fits} fits of {learner.segments.n} segments, held-out accuracy "
              f"{fit.heldout_accuracy:.3f}, gap {fit.gap:.1f} steps")
    else:
        config = resolve(TrainConfig(env=a.env, method="static", settings=StaticSettings(
            n_segments=a.segments, segment_length=a.segment_length)))
        run = NeuralRun(config)
        learner = run.learner
        t0 = time.perf_counter()
        learner.start(run.rng)
        fit = learner.fit
        s = config.method_settings
        print(f"{a.env}: {s.n_segments} segments of {s.segment_length} steps "
              f"({learner.env_steps} env steps), fit in {time.perf_counter() - t0:.1f} s, "
              f"held-out accuracy {fit.heldout_accuracy:.3f}, gap {fit.gap:.1f} steps")
    env = run.product.unwrapped
    w, h, k = env.layout.width, env.layout.height, a.per_cell
    xs = (np.arange(w * k) + 0.5) / k
    ys = (np.arange(h * k) + 0.5) / k
    grid = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2).astype(np.float32)
    phi = steps_potential(learner.net, fit, learner.dfa, 1.0, learner.gamma)
    beyond = distances(learner.dfa)
    g = learner.gamma

    def learned_steps(obs: dict[str, np.ndarray], q: int) -> np.ndarray:
        # phi = -(1 - g^steps) / (1 - g) with steps = gap * levels beyond + distance
        qq = np.full(len(obs[""]), q)
        steps = np.log1p(phi(obs, qq) * (1 - g)) / np.log(g)
        return steps - fit.gap * max(beyond[q] - 1, 0)

    if a.line is not None:
        x0, y0, x1, y1 = (float(v) for v in a.line.split(","))
        t = np.linspace(0.0, 1.0, 11)
        pts = np.stack([x0 + t * (x1 - x0), y0 + t * (y1 - y0)], -1).astype(np.float32)
        obs = {"": pts}
        true = learner.distance(obs, np.full(len(pts), a.state))
        print(f"| position | learned distance, DFA state {a.state} (steps) | true (steps) |")
        print("|---|---|---|")
        for p, lv, tv in zip(pts, learned_steps(obs, a.state), true, strict=True):
            print(f"| ({p[0]:.2f}, {p[1]:.2f}) | {lv:.2f} | {tv:.2f} |")
        return
    free = np.array([not env._blocked(float(x), float(y)) for x, y in grid])
    print("| DFA state | next subgoals | mean abs error (steps) | learned at the subgoal "
          "| true minimum at | learned minimum at | trapped share |")
    print("|---|---|---|---|---|---|---|")
    for q, goals in enumerate(learner.distance.goals):
        if not goals:
            continue
        obs = {"": grid}
        true = learner.distance(obs, np.full(len(grid), q))
        learned = learned_steps(obs, q)
        ok = np.isfinite(true)
        i, j = int(np.argmin(np.where(ok, true, np.inf))), int(np.argmin(learned))
        print(f"| {q} | {', '.join(goals)} | {np.abs(learned - true)[ok].mean():.2f} | "
              f"{learned[i]:.2f} | ({grid[i, 0]:.2f}, {grid[i, 1]:.2f}) | "
              f"({grid[j, 0]:.2f}, {grid[j, 1]:.2f}) | "
              f"{trapped_share(learned, true, free, (h * k, w * k)):.2f} |")


def trapped_share(values: np.ndarray, true: np.ndarray, free: np.ndarray,
                  shape: tuple[int, int]) -> float:
    """The share of the free points of a grid (row-major, ``shape``) with a finite true
    distance from which steepest descent on ``values`` (each move to the lowest of the
    eight neighbours, while it is lower) ends more than one step from the subgoal."""
    rows, cols = shape
    v = np.where(free, values, np.inf).reshape(rows, cols)
    index = np.arange(rows * cols).reshape(rows, cols)
    best, step = v.copy(), index.copy()
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr == dc == 0:
                continue
            src = (slice(max(dr, 0), rows + min(dr, 0)), slice(max(dc, 0), cols + min(dc, 0)))
            dst = (slice(max(-dr, 0), rows + min(-dr, 0)),
                   slice(max(-dc, 0), cols + min(-dc, 0)))
            nv = np.full((rows, cols), np.inf)
            ni = index.copy()
            nv[dst], ni[dst] = v[src], index[src]
            lower = nv < best
            best, step = np.where(lower, nv, best), np.where(lower, ni, step)
    end = step.ravel()
    while True:  # follow the moves to their fixed points (each strictly lowers the value)
        nxt = end[end]
        if np.array_equal(nxt, end):
            break
        end = nxt
    ok = free & np.isfinite(true)
    return float((true[end] > 1.0)[ok].mean()) if ok.any() else float("nan")


if __name__ == "__main__":
    main()
