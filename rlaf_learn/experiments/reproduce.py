"""The reproduction report: each study checks one claim of the paper with real runs.

A :class:`Study` names its grid (envs, methods, seeds, budget), the claim it
checks, and how to judge it from the comparison's rows (:func:`judge_outperform`
by default). :func:`run_study` runs a study's grid through
:func:`rlaf_learn.experiments.compare.run_comparison` (finished jobs of the
same config are kept, so it resumes); :func:`results_section` and
:func:`write_results` write the studies' section of ``docs/results.md`` and
their figures under ``docs/figures/results/``. Text outside the section's
markers is kept, so other sections of the file stay.
``python -m rlaf_learn.cli.reproduce`` (``make reproduce``,
:mod:`rlaf_learn.cli.reproduce`) is the command line over these.

A later study (continuous control, transfer) is one more entry of
:data:`STUDIES`, with its own claim and, if it needs one, its own judge.
"""

from __future__ import annotations

import json
import math
import os
import platform
import re
import shutil
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rlaf_learn.agents.q_learning import QConfig
from rlaf_learn.experiments.backends import Backend
from rlaf_learn.experiments.compare import JobResult, run_comparison, stale_jobs
from rlaf_learn.experiments.config import TrainConfig
from rlaf_learn.experiments.curves import METRICS, by_env, load_runs
from rlaf_learn.experiments.grid import JOB_FILE, Job, env_slug, grid, is_finished, job_dir
from rlaf_learn.experiments.plots import plot_env
from rlaf_learn.experiments.report import (
    LOWER_IS_BETTER,
    Row,
    env_sentence,
    env_table,
    horizons_sentence,
    rank_methods,
    steps_text,
    summarise,
    write_summary_csv,
)
from rlaf_learn.experiments.run_files import read_json, write_json, write_text
from rlaf_learn.experiments.stats import holm, mann_whitney_u
from rlaf_learn.experiments.version import code_version
from rlaf_spec.errors import RlafError

__all__ = ["ABLATIONS", "Ablation", "Claim", "STUDIES", "Study", "Verdict", "ablation_section",
           "judge_outperform", "results_section", "run_study", "write_results"]

BEGIN = "<!-- rlaf reproduce: begin (written by python -m rlaf_learn.cli.reproduce) -->"
END = "<!-- rlaf reproduce: end -->"
BEGIN_PREFIX = "<!-- rlaf reproduce: begin"

HOLDS, PARTLY, FAILS = "holds", "partly", "does not hold here"


@dataclass(frozen=True)
class Claim:
    """A claim of the paper: ``ours`` beat ``baselines`` on ``metric``."""

    text: str
    """The claim, as the paper makes it."""
    ours: tuple[str, ...]
    """The methods the claim is about."""
    baselines: tuple[str, ...]
    """The methods they are claimed to beat."""
    metric: str = "auc_reward"
    """The per-seed metric of :data:`rlaf_learn.experiments.report.METRICS` that decides."""
    alpha: float = 0.05
    """Significance level of each comparison (after Holm's correction)."""


@dataclass(frozen=True)
class Verdict:
    """How a claim fared: overall, and per env with the reason."""

    overall: str
    per_env: dict[str, tuple[str, str]]
    """``env -> (verdict, one-line reason)``."""


def judge_outperform(rows: Sequence[Row], claim: Claim) -> Verdict:
    """Judge "each of ``ours`` beats each baseline on ``metric``", per env and overall.

    Per env, every (ours, baseline) pair is a two-sided Mann-Whitney U test on
    the per-seed values, Holm-corrected over all pairs of that env. The claim
    *holds* on an env when every pair is a significant win, *does not hold*
    when none is, and holds *partly* otherwise. Overall: holds when it holds
    on every env, does not hold when it fails on every env, partly otherwise.
    """
    per_env: dict[str, tuple[str, str]] = {}
    envs = dict.fromkeys(r.env for r in rows)
    for env in envs:
        got = {r.method: r for r in rows if r.env == env}
        pairs = [(o, b) for o in claim.ours for b in claim.baselines if o in got and b in got]
        if not pairs:
            per_env[env] = (FAILS, "no runs of the methods the claim compares")
            continue
        # A method with no value on some seed (no training episode within the horizon)
        # cannot be compared there: such pairs are neither wins nor losses.
        undefined = [(o, b) for o, b in pairs if not all(
            math.isfinite(x) for x in (*got[o].per_seed[claim.metric],
                                       *got[b].per_seed[claim.metric]))]
        pairs = [pr for pr in pairs if pr not in undefined]
        raw = [mann_whitney_u(got[o].per_seed[claim.metric], got[b].per_seed[claim.metric])[1]
               for o, b in pairs]
        adj = holm(raw)
        wins, losses = [], []
        sign = -1.0 if claim.metric in LOWER_IS_BETTER else 1.0
        for (o, b), p in zip(pairs, adj, strict=True):
            diff = sign * (got[o].metrics[claim.metric].mean - got[b].metrics[claim.metric].mean)
            if p < claim.alpha and diff > 0:
                wins.append((o, b))
            elif p < claim.alpha and diff < 0:
                losses.append((o, b))
        n = len(pairs) + len(undefined)
        verdict = HOLDS if len(wins) == n else FAILS if not wins else PARTLY
        reason = f"{len(wins)}/{n} pairs significantly better"
        if losses:
            reason += f", {len(losses)}/{n} significantly worse"
        if undefined:
            lacking = sorted({m for pr in undefined for m in pr
                              if not all(math.isfinite(x) for x in got[m].per_seed[claim.metric])})
            reason += (f", {len(undefined)}/{n} not comparable ("
                       + ", ".join(f"`{m}`" for m in lacking) + " without a value on some seed)")
        per_env[env] = (verdict, reason)
    verdicts = [v for v, _ in per_env.values()]
    overall = (HOLDS if verdicts and all(v == HOLDS for v in verdicts)
               else FAILS if all(v == FAILS for v in verdicts) else PARTLY)
    return Verdict(overall, per_env)


DISCRETE_ENVS = (
    "rlaf/IronSword-v0", "rlaf/DungeonQuest-v0", "rlaf/BlindCraftsman-v0",
    "rlaf/BuildingBridge-v0", "rlaf/IronSwordStudent-v0", "rlaf/DungeonQuestStudent-v0",
    "rlaf/BlindCraftsmanStudent-v0", "rlaf/BuildingBridgeStudent-v0",
    "rlaf/MountainCarCollection-v0",
)
DISCRETE_METHODS = ("known", "shaping", "rm", "crm", "lpopl", "static", "dynamic", "online")
TEACHERS = DISCRETE_ENVS[:4] + DISCRETE_ENVS[-1:]
STUDENTS = DISCRETE_ENVS[4:8]


@dataclass(frozen=True)
class Study:
    """One experiment of the reproduction: a grid of runs and the claim it checks."""

    name: str
    """Short id (the runs go to ``OUT/<name>/``)."""
    title: str
    envs: tuple[str, ...]
    methods: tuple[str, ...]
    claim: Claim
    seeds: int = 10
    steps: int | None = None
    """Env-step budget of every run (``None``: each env's ``rlaf train`` default)."""
    n_envs: int | None = None
    """Parallel copies per run (``None``: the train default, the same for all methods)."""
    settings: Mapping[str, Any] = field(default_factory=dict)
    """Settings of some methods (their ``Settings`` objects); the others take their defaults."""
    judge: Callable[[Sequence[Row], Claim], Verdict] = field(default=judge_outperform)
    also: tuple[Claim, ...] = ()
    """Further claims judged on the same runs."""

    @property
    def claims(self) -> tuple[Claim, ...]:
        return (self.claim, *self.also)

    def jobs(self) -> list[Job]:
        """The study's grid."""
        agent = QConfig() if self.n_envs is None else QConfig(n_envs=self.n_envs)
        base = TrainConfig(self.envs[0], self.methods[0], steps=self.steps, agent=agent)
        return grid(base, self.envs, self.methods, self.seeds, self.settings)

    def command(self, out: str) -> str:
        """The ``rlaf compare`` command that runs the same grid."""
        parts = ["rlaf compare", "--env", ",".join(self.envs), "--methods",
                 ",".join(self.methods), "--seeds", str(self.seeds)]
        if self.steps is not None:
            parts += ["--steps", str(self.steps)]
        if self.n_envs is not None:
            parts += ["--envs", str(self.n_envs)]
        command = " ".join(parts + ["--out", f"{out}/{self.name}"])
        if self.settings:
            command += " (with the settings of " + ", ".join(self.settings) + " in STUDIES)"
        return command


#: Every study of the reproduction, in the order of the report.
STUDIES: tuple[Study, ...] = (
    Study(
        name="discrete",
        title="Learned rewards against automaton baselines on the discrete tasks",
        envs=DISCRETE_ENVS, methods=DISCRETE_METHODS,
        claim=Claim(
            text="RLAF's static and dynamic variants outperform the hand-crafted known reward, "
                 "DFA reward shaping, reward machines (with and without counterfactual "
                 "experience) and LPOPL-style potential shaping in reward per cumulative "
                 "env steps.",
            ours=("static", "dynamic"), baselines=("known", "shaping", "rm", "crm", "lpopl")),
        also=(Claim(
            text="This project's goal for `online` (issue 10): it needs fewer env steps than "
                 "`crm` until the greedy policy succeeds in >= 95% of episodes at <= 1.1x "
                 "the optimal length (on at least 4 of the 5 teacher tasks and 3 of the 4 "
                 "students).",
            ours=("online",), baselines=("crm",), metric="steps_to_95"),),
    ),
)


@dataclass(frozen=True)
class Ablation:
    """Variants of one method on some envs: what each of its parts is worth.

    Each variant is a study of its own (``OUT/<name>/<label>/``), so its runs
    resume like any comparison's; :func:`ablation_section` tabulates env steps
    to the criterion per env and variant.
    """

    name: str
    title: str
    envs: tuple[str, ...]
    variants: Mapping[str, tuple[str, Any]]
    """``label -> (method, its Settings or None for its defaults)``, in table order."""
    seeds: int = 10
    steps: int | None = None
    """Env-step budget of every run (``None``: each env's default)."""
    text: str = ""
    """What the variants are (a paragraph above the table)."""

    def studies(self) -> list[Study]:
        """One study per variant, named ``<name>/<label>``."""
        out = []
        for label, (method, settings) in self.variants.items():
            claim = Claim(label, (method,), ())
            slug = re.sub(r"[^a-z0-9]+", "-", label.lower()).strip("-")
            out.append(Study(f"{self.name}/{slug}", f"{self.title}: {label}", self.envs,
                             (method,), claim, seeds=self.seeds, steps=self.steps,
                             settings={method: settings} if settings is not None else {}))
        return out


def _online(**changes: Any) -> tuple[str, Any]:
    from rlaf_learn.methods.online import OnlineSettings

    return "online", OnlineSettings(**changes)


#: What each part of ``online`` is worth (issue 10): on the five teacher tasks.
ABLATIONS: tuple[Ablation, ...] = (
    Ablation(
        name="online-ablation",
        title="What each part of `online` is worth",
        envs=TEACHERS,
        steps=200_000,  # every variant that converges at all does so well before
        seeds=5,
        variants={
            "online": ("online", None),
            "no relabelling": _online(relabel=False),
            "no potential form": _online(shaping="arrival"),
            "no Q correction": _online(correct_q=False),
            "q_init 0": _online(q_init=0.0),
            "no fit (prior only)": _online(fit_iterations=0),
            "prior: DFA level": _online(prior="level"),
            "distance: euclidean": _online(distance="euclidean"),
            "distance: manhattan": _online(distance="manhattan"),
            "distance: none": _online(distance="none"),
            "crm": ("crm", None),
        },
        text="`online` with its defaults (the value prior read off the subtask score's "
             "parts with graph distances, `q_init` -20, refits from relabelled windows, Q "
             "correction), then each "
             "part taken away or changed: windows only from the DFA state they had (*no "
             "relabelling*); the learned potential given as a reward on arrival, "
             "`r = -c + phi(s', q')`, instead of `gamma phi(s', q') - phi(s, q)` (*no "
             "potential form*, which no longer keeps the optimal policy); no shift of the "
             "Q-values at refits (*no Q correction*); a zero-initialised Q-table (*q_init 0*); "
             "the prior alone, never refitted (*no fit*); the DFA's progress level as the "
             "prior, without distances; and "
             "the subtask score's distance (the prior's and the windows') as straight "
             "lines, city blocks, or none. `crm` for reference.",
    ),
)


def ablation_section(ablation: Ablation, out: Path) -> list[str]:
    """The Markdown of an ablation: env steps to the criterion, per env and variant."""
    studies = ablation.studies()
    cells: dict[tuple[str, str], str] = {}
    for label, study in zip(ablation.variants, studies, strict=True):
        folder = out / study.name
        jobs = study.jobs()
        done = [j for j in jobs if is_finished(job_dir(folder, j))]
        for r in summarise(load_runs(folder, done)):
            text = steps_text(r)
            if len(r.seeds) < ablation.seeds:
                text += f" ({len(r.seeds)} seeds)"
            cells[(r.env, label)] = text
    labels = list(ablation.variants)
    lines = [f"### {ablation.title}", "", ablation.text, "",
             f"Env steps to the criterion (mean [95% interval] over {ablation.seeds} seeds, "
             + (f"budget {ablation.steps:,} env steps" if ablation.steps else
                "each env's default budget") + "); "
             "the runs: `python -m rlaf_learn.cli.reproduce --studies "
             f"{ablation.name}`.", "",
             "| env | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    for env in ablation.envs:
        lines.append(f"| `{env}` | " + " | ".join(cells.get((env, k), "-") for k in labels)
                     + " |")
    return lines + [""]


def _add_wall(folder: Path, seconds: float) -> None:
    """Add ``seconds`` to the wall time the study's runs took (``timing.json``)."""
    path = folder / "timing.json"
    try:
        old = read_json(path, "timing file") if path.is_file() else {}
    except RlafError:
        old = {}
    write_json(path, {"wall_s": round(old.get("wall_s", 0.0) + seconds, 1),
                      "sessions": old.get("sessions", 0) + 1})


def run_study(study: Study, out: Path, backend: Backend = "local", workers: int | None = None,
              address: str | None = None,
              on_result: Callable[[JobResult], None] | None = None,
              overwrite: bool = False) -> list[JobResult]:
    """Run ``study``'s jobs not yet finished in ``out/<name>/``; count the wall time spent."""
    t0 = time.perf_counter()
    results = run_comparison(study.jobs(), out / study.name, backend, workers, address,
                             on_result, overwrite=overwrite)
    if any(r.status != "skipped" for r in results):
        _add_wall(out / study.name, time.perf_counter() - t0)
    return results


def _run_code(path: Path) -> str:
    """The code version a run folder records in its ``job.json`` (``unknown`` if none)."""
    try:
        return str(json.loads((path / JOB_FILE).read_text(encoding="utf-8"))
                   .get("code", "unknown"))
    except (OSError, ValueError, AttributeError):
        return "unknown"


def results_section(studies: Sequence[Study], out: Path, figures: Path, docs: Path,
                    command: str, ablations: Sequence[Ablation] = ()) -> str:
    """The Markdown of the studies' section, from the finished runs in ``out``.

    Copies each env's overview figure (PNG) and headline plot (SVG) into
    ``figures`` and links them relative to ``docs``.
    """
    lines = [BEGIN, "", "## Reproduction of the paper's claims", "",
             f"Produced by `{command}` (`make reproduce`; report written at commit "
             f"`{code_version()}`) on "
             f"{os.cpu_count()} cores ({platform.machine()}, Python "
             f"{platform.python_version()}).", "",
             "Every number is a real run: mean over seeds with a 95% t-interval in brackets. "
             "A claim is judged per env with two-sided Mann-Whitney U tests on the per-seed "
             "values, Holm-corrected over the pairs of that env at level 0.05: it *holds* when "
             "every pair is a significant win, *does not hold here* when none is, *partly* "
             "otherwise. Every method is evaluated greedily at the same env-step points "
             "(every 640 env steps up to 100,000, then every 6,400; reward data counted), "
             "so that no method reaches the criterion at its first evaluation (DESIGN 5.2). "
             "*env steps to 95%* is the headline: env steps until the greedy policy "
             "succeeds in >= 95% of 10 episodes at <= 1.1x the optimal length. *reward "
             "AUC* is the area under reward per cumulative steps (true return of the "
             "training episodes against env steps spent, reward data included) up to the "
             "env's reward horizon, where the fastest method's curve has converged, divided "
             "by it (each env's table says where that is).", ""]
    for study in studies:
        jobs = study.jobs()
        folder = out / study.name
        stale = {j.key for j, _ in stale_jobs(folder, jobs)} if folder.is_dir() else set()
        done = [j for j in jobs if is_finished(job_dir(folder, j)) and j.key not in stale]
        runs = load_runs(folder, done)
        rows = summarise(runs)
        if folder.is_dir() and rows:
            write_summary_csv(rows, folder / "summary.csv")
        verdict = study.judge(rows, study.claim) if rows else None
        train_s = sum(w for r in rows for w in r.per_seed["wall_s"] if math.isfinite(w))
        codes = Counter(_run_code(job_dir(folder, j)) for j in done)
        timing = folder / "timing.json"
        spent = (json.loads(timing.read_text(encoding="utf-8")) if timing.is_file()
                 else {})
        lines += [f"### {study.title}", "",
                  f"**Claim.** {study.claim.text}", "",
                  f"**Grid.** {len(study.envs)} envs x {len(study.methods)} methods x "
                  f"{study.seeds} seeds, budget "
                  + (f"{study.steps:,} env steps" if study.steps else "each env's train default")
                  + f"; `{study.command('runs/reproduce')}`."
                  + (f" Running them took {spent['wall_s'] / 60:.0f} min of wall time with "
                     f"{os.cpu_count()} cores (over {spent['sessions']} call(s))." if spent
                     else "")
                  + (f" The runs' own wall times add up to {train_s / 60:.0f} core-minutes."
                     if train_s else "")
                  + (" Runs made with the code at " + ", ".join(
                      f"`{c}` ({n} runs)" for c, n in codes.most_common()) + "."
                     if codes else ""), ""]
        if verdict is None:
            lines += ["No finished runs yet.", ""]
            continue
        lines += [f"**Verdict: {verdict.overall}.**", ""]
        if len(done) < len(jobs):
            have = {j.key for j in done}
            missing = sorted({j.env for j in jobs if j.key not in have})
            lines += [f"Not complete: {len(done)} of {len(jobs)} runs finished; missing runs "
                      f"on {', '.join(f'`{e}`' for e in missing)}"
                      + (f" ({len(stale)} finished with other settings: rerun with "
                         "--overwrite)" if stale else "")
                      + ". Rerun the command to finish them (finished runs are kept).", ""]
        n_env = len({r.env for r in rows})
        final = []
        for m in study.methods:
            mine = [r for r in rows if r.method == m]
            good = sum(r.metrics["final_success"].mean >= 0.95
                       and r.metrics["length_ratio"].mean <= 1.05 for r in mine)
            final.append(f"`{m}` {good}/{len(mine)}")
        lines += ["**Final policies.** Envs where the greedy policy at the end of training "
                  f"succeeds in >= 95% of episodes within 5% of the optimal length (of {n_env}): "
                  + ", ".join(final) + ". The claim is about the way there: reward per "
                  "cumulative env steps.", ""]
        lines += _claim_table(rows, study.claim, verdict)
        for claim in study.also:
            v = study.judge(rows, claim)
            lines += [f"**Claim.** {claim.text}", "", f"**Verdict: {v.overall}.**", ""]
            lines += _claim_table(rows, claim, v)
        ranks = rank_methods(rows)
        figures.mkdir(parents=True, exist_ok=True)
        for env, methods in by_env(runs).items():
            env_rows = [r for r in rows if r.env == env]
            plots = plot_env(env, methods, folder / "plots" / env_slug(env))
            png = figures / f"{study.name}-{env_slug(env)}.png"
            shutil.copyfile(plots["overview"], png)
            shutil.copyfile(plots["reward_per_steps"].with_suffix(".svg"),
                            png.with_name(png.stem + "-reward_per_steps.svg"))
            rel = os.path.relpath(png, docs)
            sentence = [env_sentence(ranks[env], env_rows), ""] if env in ranks else []
            lines += [f"#### `{env}`", "", *sentence, *env_table(env_rows), "",
                      horizons_sentence(env_rows[0]), "", f"![{env}]({rel})", ""]
    for ablation in ablations:
        lines += ablation_section(ablation, out)
    lines.append(END)
    return "\n".join(lines) + "\n"


def _claim_table(rows: Sequence[Row], claim: Claim, verdict: Verdict) -> list[str]:
    """Per env: the verdict, why, the best method on the claim's metric, ours, the best
    baseline."""
    ranks = rank_methods(rows, claim.metric)
    title = next(t for k, t, _ in METRICS if k == claim.metric)
    sign = -1.0 if claim.metric in LOWER_IS_BETTER else 1.0
    lines = ["| env | verdict | why | best method | "
             + " | ".join(f"{m} ({title})" for m in claim.ours) + " | best baseline |",
             "|---|---|---|---|" + "---|" * len(claim.ours) + "---|"]
    for env, (v, why) in verdict.per_env.items():
        got = {r.method: r for r in rows if r.env == env}
        base = [got[b] for b in claim.baselines if b in got]
        best_base = max(base, key=lambda r: sign * r.metrics[claim.metric].mean, default=None)

        def shown(r: Row) -> str:
            return steps_text(r) if claim.metric == "steps_to_95" else \
                r.metrics[claim.metric].fmt()

        ours = " | ".join(shown(got[o]) if o in got else "-" for o in claim.ours)
        bb = f"`{best_base.method}` {shown(best_base)}" if best_base else "-"
        best = f"`{ranks[env].best}`" if env in ranks else "-"
        lines.append(f"| `{env}` | {v} | {why} | {best} | {ours} | {bb} |")
    return lines + [""]


def write_results(path: Path, section: str) -> Path:
    """Put ``section`` into ``path`` between the markers, keeping the rest of the file."""
    if path.is_file():
        text = path.read_text(encoding="utf-8")
        # Any begin marker counts: older versions named another module in it.
        begin = text.find(BEGIN_PREFIX)
        if begin >= 0 and END in text[begin:]:
            head, rest = text[:begin], text[begin:]
            tail = rest.split(END, 1)[1].lstrip("\n")
            text = head + section + ("\n" + tail if tail else "")
        else:
            text = text.rstrip("\n") + "\n\n" + section
    else:
        text = "# Results\n\nWhat the shipped methods achieve, from real runs.\n\n" + section
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_text(path, text)
