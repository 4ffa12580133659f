"""Tests of the comparison runner (rlaf_learn.experiments.grid, backends, compare) and
`rlaf compare`.

A fake job function checks the machinery (skipping, stale jobs, failures, crashes, scratch
folders) in milliseconds; the end-to-end tests run real training on a
2 envs x 2 methods x 2 seeds grid with a tiny budget: a resumed comparison
after a kill, and the Ray backend against the local one.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

import rlaf_learn
from rlaf_learn import cli
from rlaf_learn.agents.q_learning import QConfig
from rlaf_learn.cli.compare import jobs_from_args
from rlaf_learn.experiments import backends
from rlaf_learn.experiments.backends import JobOutcome, execute, scratch_folder
from rlaf_learn.experiments.compare import install, pending_jobs, run_comparison
from rlaf_learn.experiments.grid import (
    SCRATCH_DIR,
    Job,
    config_key,
    finished_folders,
    grid,
    is_finished,
    job_dir,
    resolved_json,
)
from rlaf_learn.experiments.run_files import lock_folder
from rlaf_learn.experiments.train import EvalConfig, TrainConfig, resolve
from rlaf_learn.methods.rlaf import DynamicSettings, StaticSettings
from rlaf_spec.errors import RlafError

ENVS = ["rlaf/IronSword-v0", "rlaf/DungeonQuest-v0"]
METHODS = ["known", "crm"]
TINY = ["--seeds", "2", "--steps", "4096", "--envs", "16", "--eval-every", "1024"]
TINY_BASE = TrainConfig(ENVS[0], steps=4096, agent=QConfig(n_envs=16),
                        evaluation=EvalConfig(eval_every=1024))


def base(steps: int = 100) -> TrainConfig:
    return TrainConfig(ENVS[0], "known", steps=steps)


def fake_execute(job: Job, scratch_root: Path | None) -> JobOutcome:
    """A stand-in for training: instant, and failing or crashing on request (by seed)."""
    if job.seed == 7:
        raise ValueError("boom")
    if job.seed == 8:  # dies as a SIGKILL would, leaving its scratch folder
        assert scratch_root is not None
        scratch_folder(scratch_root, job, os.getpid()).mkdir(parents=True)
        os._exit(3)
    if job.seed == 9:
        return JobOutcome(job, False, error="bad option")
    summary = {"success_rate": 1.0, "mean_length": 10.0 + job.seed, "env_steps": 100,
               "wall_s": 0.0, "pid": os.getpid()}
    return JobOutcome(job, True, {
        "summary.json": json.dumps(summary).encode(),
        "metrics.csv": b"env_steps,episode,length,success,true_return\n50,1,10,1,1.0\n",
        "sub/extra.txt": b"x"})


def test_grid_varies_env_method_seed_and_takes_settings_from_the_base() -> None:
    b = TrainConfig(ENVS[0], "static", steps=1000, settings=StaticSettings(n_segments=50))
    jobs = grid(b, ENVS, ["static", "dynamic", "known"], [3, 5])
    assert len(jobs) == 12 and len({j.key for j in jobs}) == 12
    assert [j.key for j in jobs[:3]] == ["rlaf_IronSword-v0/static/seed3",
                                         "rlaf_IronSword-v0/static/seed5",
                                         "rlaf_IronSword-v0/dynamic/seed3"]
    by = {(j.env, j.method): j.config for j in jobs}
    assert by[ENVS[1], "static"].settings == StaticSettings(n_segments=50)
    assert by[ENVS[1], "dynamic"].settings is None  # not the base's method: its defaults
    assert all(j.config.steps == 1000 for j in jobs)
    own = grid(b, methods=["static", "dynamic"], seeds=1,
               settings={"dynamic": DynamicSettings(round_segments=7)})
    assert own[1].config.settings == DynamicSettings(round_segments=7)
    assert own[0].config.settings == StaticSettings(n_segments=50)
    assert Job.from_json(json.loads(json.dumps(jobs[1].to_json()))) == jobs[1]
    assert [j.key for j in grid(base())] == ["rlaf_IronSword-v0/known/seed0"]
    bad: dict[str, Any]
    # A tabular-only method on a continuous env (no table; the neural route lacks it).
    for bad in ({"methods": []}, {"seeds": 0},
                {"envs": ["rlaf/IronSwordContinuous-v0"], "methods": ["static-pref"]},
                {"methods": ["nope"]}, {"settings": {"rm": None}}, {"seeds": [1, 1]}):
        with pytest.raises(RlafError):
            grid(base(), **bad)
    # The automaton baselines run there, on TD3.
    (job,) = grid(base(), envs=["rlaf/IronSwordContinuous-v0"], methods=["crm"], seeds=1)
    assert resolve(job.config).agent_type == "td3"


def test_the_key_of_a_job_is_its_resolved_config() -> None:
    explicit = config_key(replace(base(), steps=None))
    assert explicit["steps"] == 1_500_000  # a default and the same value given are one key
    assert config_key(replace(base(), steps=1_500_000)) == explicit
    assert config_key(replace(base(), checkpoint_seconds=5.0)) == config_key(base())
    assert config_key(replace(base(), agent=QConfig(lr=0.3))) != config_key(base())


def test_local_backend_skips_finished_and_reports_failures(tmp_path: Path) -> None:
    jobs = grid(base(), ENVS, ["known"], [0, 1, 7, 8, 9])
    seen: list[object] = []
    results = run_comparison(jobs, tmp_path, workers=2, execute_fn=fake_execute,
                             on_result=seen.append)
    assert len(results) == len(jobs) == len(seen)
    status = {r.job.key: r for r in results}
    for j in jobs:
        assert status[j.key].status == ("done" if j.seed < 7 else "failed"), status[j.key]
    assert status["rlaf_IronSword-v0/known/seed7"].error == "ValueError: boom"
    assert "exit code 3" in status["rlaf_DungeonQuest-v0/known/seed8"].error
    assert status["rlaf_IronSword-v0/known/seed9"].error == "bad option"
    assert len(list((tmp_path / "failed").glob("*.txt"))) == 6
    assert "Traceback" in (tmp_path / "failed" / "rlaf_IronSword-v0__known__seed7.txt"
                           ).read_text()
    assert not (tmp_path / SCRATCH_DIR).exists()  # the crashed job's folder is gone
    done = job_dir(tmp_path, jobs[0])
    assert is_finished(done) and (done / "sub" / "extra.txt").read_text() == "x"
    recorded = json.loads((done / "job.json").read_text())
    assert recorded["config"] == resolved_json(jobs[0].config) and recorded["code"]
    assert Job.from_json(recorded).config == resolve(jobs[0].config)
    # one fresh process per job
    pids = {json.loads((job_dir(tmp_path, j) / "summary.json").read_text())["pid"]
            for j in jobs if j.seed < 7}
    assert len(pids) == 4
    again = run_comparison(jobs, tmp_path, workers=2, execute_fn=fake_execute)
    assert sorted(r.status for r in again).count("skipped") == 4
    assert {r.job.key for r in again if r.status != "skipped"} == {
        j.key for j in jobs if j.seed >= 7}
    assert [p.relative_to(tmp_path).as_posix() for p in finished_folders(tmp_path)] == [
        j.key for j in jobs if j.seed < 7]


def test_a_grid_of_other_settings_refuses_or_reruns_the_stale_jobs(tmp_path: Path) -> None:
    jobs = grid(base(100), methods=["known", "crm"], seeds=2)
    run_comparison(jobs, tmp_path, workers=2, execute_fn=fake_execute)
    before = {j.key: (job_dir(tmp_path, j) / "summary.json").stat().st_mtime_ns for j in jobs}
    more = grid(base(200), methods=["known", "crm"], seeds=2)
    with pytest.raises(RlafError) as err:
        run_comparison(more, tmp_path, workers=2, execute_fn=fake_execute)
    message = str(err.value)
    assert "\n" not in message and "steps is 100 there, 200 in this grid" in message
    assert "--overwrite" in message and "another --out" in message
    assert {j.key: (job_dir(tmp_path, j) / "summary.json").stat().st_mtime_ns
            for j in jobs} == before  # nothing ran, nothing was replaced
    # other settings of one method: only its jobs are stale
    mixed = grid(base(100), methods=["known", "crm"], seeds=2,
                 settings={"crm": None}) + grid(replace(base(100), agent=QConfig(lr=0.3)),
                                                methods=["rm"], seeds=1)
    assert [j.key for j in pending_jobs(tmp_path, mixed)] == ["rlaf_IronSword-v0/rm/seed0"]
    lr = [replace(j, config=replace(j.config, agent=QConfig(lr=0.3))) if j.method == "crm"
          else j for j in jobs]
    with pytest.raises(RlafError, match="agent.lr is 0.5 there, 0.3 in this grid"):
        pending_jobs(tmp_path, lr)
    results = run_comparison(lr, tmp_path, workers=2, execute_fn=fake_execute, overwrite=True)
    assert {r.job.key: r.status for r in results} == {
        j.key: "done" if j.method == "crm" else "skipped" for j in jobs}
    assert pending_jobs(tmp_path, lr) == []
    stored = json.loads((job_dir(tmp_path, lr[2]) / "job.json").read_text())
    assert stored["config"]["agent"]["lr"] == 0.3


def test_two_comparisons_never_share_a_folder(tmp_path: Path) -> None:
    # as a running comparison holds it
    with lock_folder(tmp_path), pytest.raises(RlafError, match="in use by another rlaf run"):
        run_comparison(grid(base()), tmp_path, execute_fn=fake_execute)
    (tmp_path / "file").write_text("x")
    with pytest.raises(RlafError, match="is a file"):
        run_comparison(grid(base()), tmp_path / "file", execute_fn=fake_execute)
    with pytest.raises(RlafError, match="a part of the path is a file"):
        run_comparison(grid(base()), tmp_path / "file" / "sub", execute_fn=fake_execute)


def test_unfinished_folders_are_replaced(tmp_path: Path) -> None:
    job = Job(base())
    d = job_dir(tmp_path, job)
    d.mkdir(parents=True)
    (d / "summary.json").write_text('{"success_rate": 1.0,')  # torn write
    (d / "stale.txt").write_text("old")
    assert not is_finished(d) and pending_jobs(tmp_path, [job]) == [job]
    install(tmp_path, fake_execute(job, None))
    assert is_finished(d) and not (d / "stale.txt").exists()
    assert pending_jobs(tmp_path, [job]) == []


def test_scratch_folders_of_dead_processes_are_swept(tmp_path: Path) -> None:
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    left = tmp_path / SCRATCH_DIR / f"x__known__seed0.{dead.pid}"
    (left / "checkpoint").mkdir(parents=True)
    mine = tmp_path / SCRATCH_DIR / f"y__known__seed0.{os.getpid()}"
    mine.mkdir()
    run_comparison(grid(base()), tmp_path, workers=1, execute_fn=fake_execute)
    assert not left.exists() and mine.exists()  # a live process keeps its folder


def test_execute_runs_train_in_process_and_reports_errors(tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch
                                                          ) -> None:
    ok = execute(Job(replace(TINY_BASE, method="known")), tmp_path)
    assert ok.ok, ok.error
    assert {"summary.json", "metrics.csv", "config.json", "eval.csv"} <= set(ok.files)
    assert not any(name.startswith("checkpoint") for name in ok.files)
    assert json.loads(ok.files["config.json"])["steps"] == 4096
    bad = execute(Job(TrainConfig(ENVS[0], "static", steps=10)), tmp_path)
    assert not bad.ok and bad.error.startswith("--steps 10 is too small") and not bad.files
    assert "Traceback" not in bad.log

    def broken(config: TrainConfig, out: Path) -> None:
        raise ZeroDivisionError("no")

    monkeypatch.setattr(backends, "train", broken)
    crash = execute(Job(base()), tmp_path)
    assert crash.error == "ZeroDivisionError: no" and "Traceback" in crash.log
    assert list(tmp_path.iterdir()) == []  # every scratch folder removed


def test_compare_cli_turns_every_train_flag_into_the_grid(tmp_path: Path) -> None:
    def jobs(*argv: str) -> list[Job]:
        args = cli.build_parser().parse_args(["compare", *argv, "--out", str(tmp_path)])
        return jobs_from_args(args)

    got = jobs("--env", ",".join(ENVS), "--methods", "known,static,dynamic", "--seeds", "2",
               "--steps", "5000", "--lr", "0.25", "--segments", "40", "--reward-epochs", "3")
    assert len(got) == 12 and {j.config.steps for j in got} == {5000}
    assert {j.config.agent.lr for j in got} == {0.25}
    by = {j.method: j.config.settings for j in got}
    assert by["known"] is None or type(by["known"]).__name__ == "NoSettings"
    assert by["static"].n_segments == 40 and by["static"].reward.epochs == 3
    assert by["dynamic"].reward.epochs == 3  # a shared setting reaches every method having it
    assert by["dynamic"].round_segments == DynamicSettings().round_segments
    saved = tmp_path / "config.json"
    saved.write_text(json.dumps(TrainConfig(ENVS[1], "static", steps=777,
                                            settings=StaticSettings(n_segments=9)).to_json()))
    from_file = jobs("--config", str(saved), "--methods", "static,known", "--seeds", "1")
    assert [(j.env, j.config.steps) for j in from_file] == [(ENVS[1], 777)] * 2
    assert from_file[0].config.settings.n_segments == 9


def test_compare_cli_rejects_mistakes(capsys: pytest.CaptureFixture[str],
                                      tmp_path: Path) -> None:
    for argv in (["--env", "rlaf/IronSwordContinuous-v0", "--methods", "static-pref"],
                 ["--env", "rlaf/Nope-v0"],
                 ["--env", ENVS[0], "--methods", "known,nope"],
                 ["--env", ENVS[0], "--seeds", "0"], ["--methods", "known"],
                 ["--env", ENVS[0], "--methods", "known,crm", "--segments", "10"],
                 ["--env", ENVS[0], "--lr", "7"]):
        assert cli.main(["compare", *argv, "--out", str(tmp_path)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("rlaf: error:") and len(err.strip().splitlines()) == 1, err
    for argv in (["--seed", "3"], ["--train-args", "--lr 0.3"]):  # not flags of compare
        with pytest.raises(SystemExit) as exit_:
            cli.main(["compare", "--env", ENVS[0], *argv, "--out", str(tmp_path)])
        assert exit_.value.code == 2
    assert not any(tmp_path.iterdir())


def test_compare_api_runs_and_reports(tmp_path: Path) -> None:
    jobs = rlaf_learn.grid(base(), methods=["known", "crm"], seeds=2)
    done = rlaf_learn.compare(jobs, tmp_path, workers=2, plots=False, execute_fn=fake_execute)
    assert done.count("done") == 4 and done.report == tmp_path / "report.md"
    assert done.report.read_text().count("| `known` | 2 |") == 1


def _rlaf(*args: str) -> list[str]:
    return [sys.executable, "-m", "rlaf_learn.cli", *args]


def _summary_rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return [{k: v for k, v in r.items() if not k.startswith("wall_s")} for r in rows]


@pytest.mark.slow
def test_killed_comparison_resumes_only_missing_jobs(tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    argv = _rlaf("compare", "--env", ",".join(ENVS), "--methods", ",".join(METHODS), *TINY,
                 "--out", str(out), "--workers", "1", "--no-plots")
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    jobs = grid(TINY_BASE, ENVS, METHODS, 2)
    deadline = time.monotonic() + 120
    while sum(is_finished(job_dir(out, j)) for j in jobs) < 2:  # wait for progress
        assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
        assert time.monotonic() < deadline, "no job finished within 120 s"
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    before = {j.key: (job_dir(out, j) / "summary.json").stat().st_mtime_ns
              for j in jobs if is_finished(job_dir(out, j))}
    assert 2 <= len(before) < len(jobs)
    rerun = subprocess.run(argv, capture_output=True, text=True, check=False)
    assert rerun.returncode == 0, rerun.stderr
    assert f"{len(jobs) - len(before)} jobs run, {len(before)} already finished" in rerun.stderr
    assert all(is_finished(job_dir(out, j)) for j in jobs)
    after = {k: (out / k / "summary.json").stat().st_mtime_ns for k in before}
    assert after == before
    assert not (out / SCRATCH_DIR).exists()  # the killed job's scratch folder is gone
    rows = _summary_rows(out / "summary.csv")
    assert [(r["env"], r["method"]) for r in rows] == [(e, m) for e in ENVS for m in METHODS]
    assert (out / "report.md").read_text().count("Mann-Whitney") == len(ENVS)
    other = subprocess.run([*argv[:-1], "--eval-every", "2048", "--no-plots"],
                           capture_output=True, text=True, check=False)
    assert other.returncode == 2 and len(other.stderr.strip().splitlines()) == 1
    assert "evaluation.eval_every is 1024 there, 2048 in this grid" in other.stderr


@pytest.mark.slow
def test_ray_backend_gives_the_local_summary(tmp_path: Path) -> None:
    try:
        import ray
    except ImportError:
        if os.environ.get("CI"):
            raise
        print("skipping: ray is not installed (pip install -e '.[ray]'); CI installs it")
        pytest.skip("ray is not installed (pip install -e '.[ray]')")
    grid_argv = ["compare", "--env", ",".join(ENVS), "--methods", ",".join(METHODS), *TINY,
                 "--no-plots"]
    assert cli.main([*grid_argv, "--out", str(tmp_path / "local"), "--workers", "2"]) == 0
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        assert cli.main([*grid_argv, "--out", str(tmp_path / "ray"), "--backend", "ray"]) == 0
    finally:
        ray.shutdown()
    local = _summary_rows(tmp_path / "local" / "summary.csv")
    assert len(local) == len(ENVS) * len(METHODS)
    assert _summary_rows(tmp_path / "ray" / "summary.csv") == local
    for j in grid(TINY_BASE, ENVS, METHODS, 2):
        a = (tmp_path / "local" / j.key / "metrics.csv").read_text()
        assert (tmp_path / "ray" / j.key / "metrics.csv").read_text() == a


@pytest.mark.slow
def test_the_python_example_of_the_docs_runs(tmp_path: Path) -> None:
    doc = (Path(__file__).parent.parent / "docs" / "experiments.md").read_text()
    (example,) = [block.split("```", 1)[0] for block in doc.split("```python\n")[1:]]
    script = tmp_path / "example.py"
    script.write_text(example)
    run = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                         text=True, check=False)
    assert run.returncode == 0, run.stderr
    assert run.stdout.startswith("6 jobs run; runs/cmp-python/report.md")
    report = (tmp_path / "runs" / "cmp-python" / "report.md").read_text()
    assert "| `static` | 2 |" in report
    stored = json.loads((tmp_path / "runs" / "cmp-python" / "rlaf_IronSword-v0" / "static"
                         / "seed1" / "job.json").read_text())
    assert stored["config"]["settings"]["n_segments"] == 500


@pytest.mark.slow
def test_jobs_stop_and_clean_up_when_the_driver_is_killed(tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    proc = subprocess.Popen(_rlaf("compare", "--env", ENVS[0], "--methods", "known",
                                  "--seeds", "1", "--steps", "50_000_000", "--workers", "1",
                                  "--out", str(out), "--no-plots"),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    # the job notices that its driver is gone, stops and removes its folder
    _kill_driver_and_see_the_job_end(proc, out / SCRATCH_DIR)


def _kill_driver_and_see_the_job_end(driver: subprocess.Popen[bytes], scratch: Path) -> None:
    """Wait for the one job of ``driver`` to start (its folder in ``scratch``), SIGKILL the
    driver, and assert that the job process ends within 30 s, its folder removed."""
    deadline = time.monotonic() + 60
    while not (scratch.is_dir() and any(scratch.iterdir())):  # the job has started
        assert driver.poll() is None, driver.stderr.read().decode() if driver.stderr else ""
        assert time.monotonic() < deadline, "the job did not start in 60 s"
        time.sleep(0.05)
    (folder,) = scratch.iterdir()
    driver.send_signal(signal.SIGKILL)
    driver.wait()
    if driver.stderr is not None:
        driver.stderr.close()
    pid = int(folder.name.rpartition(".")[2])
    deadline = time.monotonic() + 30
    while True:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            break
        assert time.monotonic() < deadline, "the job process outlived its driver by 30 s"
        time.sleep(0.1)
    assert not folder.exists()


DRIVER = """
import sys
from pathlib import Path
sys.path.insert(0, {tests!r})
from interrupt import stubborn_execute
from rlaf_learn.experiments.backends import run_local
from rlaf_learn.experiments.grid import grid
from rlaf_learn.experiments.train import TrainConfig
jobs = grid(TrainConfig({env!r}, "known", steps=100), seeds=[0])
for _ in run_local(jobs, workers=1, execute_fn=stubborn_execute, scratch_root=Path({root!r})):
    pass
"""


@pytest.mark.slow
def test_a_job_that_ignores_ctrl_c_is_ended_by_force_when_its_driver_is_killed(
        tmp_path: Path) -> None:
    # The watcher's last resort: the job ignores the SIGINT its watcher sends when the
    # driver is gone, so after the grace period the watcher removes the scratch folder and
    # ends the process itself.
    root = tmp_path / "scratch"
    driver = subprocess.Popen(
        [sys.executable, "-c", DRIVER.format(tests=str(Path(__file__).parent), env=ENVS[0],
                                             root=str(root))],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _kill_driver_and_see_the_job_end(driver, root)
