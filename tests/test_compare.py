"""Tests of the experiment runner (rlaf_learn.experiments.compare) and `rlaf compare`.

A fake job function checks the machinery (skipping, failures, crashes) in
milliseconds; the end-to-end tests run the real `rlaf train` on a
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
from pathlib import Path

import pytest

from rlaf_learn import cli
from rlaf_learn.experiments.compare import (
    Job,
    JobOutcome,
    execute,
    finished_jobs,
    install,
    is_finished,
    job_dir,
    job_grid,
    pending_jobs,
    run_comparison,
)
from rlaf_spec.errors import RlafError

ENVS = ["rlaf/IronSword-v0", "rlaf/DungeonQuest-v0"]
METHODS = ["known", "crm"]
TINY = ["--seeds", "2", "--steps", "4096", "--envs", "16", "--train-args",
        "--eval-every 1024"]


def fake_execute(job: Job) -> JobOutcome:
    """A stand-in for `rlaf train`: instant, and failing or crashing on request."""
    if job.method == "boom":
        raise ValueError("boom")
    if job.method == "crash":
        os._exit(3)
    if job.method == "refuse":
        return JobOutcome(job, False, error="rlaf train exited with status 2: bad option")
    summary = {"success_rate": 1.0, "mean_length": 10.0 + job.seed, "env_steps": 100,
               "wall_s": 0.0, "pid": os.getpid()}
    return JobOutcome(job, True, {
        "summary.json": json.dumps(summary).encode(),
        "metrics.csv": b"env_steps,episode,length,success,true_return\n50,1,10,1,1.0\n",
        "sub/extra.txt": b"x"})


def test_grid_keys_and_train_arguments() -> None:
    jobs = job_grid(ENVS, METHODS, [3, 5], 1000, n_envs=8, extra=["--lr", "0.3"])
    assert len(jobs) == 8 and len({j.key for j in jobs}) == 8
    assert jobs[0].key == "rlaf_IronSword-v0/known/seed3"
    argv = jobs[0].train_argv("o")
    assert argv[:2] == ["train", "--env"] and argv[-4:] == ["--envs", "8", "--lr", "0.3"]
    assert cli.build_parser().parse_args(argv).command == "train"
    assert Job.from_json(json.loads(json.dumps(jobs[1].to_json()))) == jobs[1]
    assert "--steps" not in Job("rlaf/IronSword-v0", "known", 0).train_argv("o")
    with pytest.raises(RlafError):
        job_grid(ENVS, [], 2, 10)


def test_local_backend_skips_finished_and_reports_failures(tmp_path: Path) -> None:
    jobs = job_grid(ENVS, ["known", "boom", "crash", "refuse"], 2, 100)
    seen = []
    results = run_comparison(jobs, tmp_path, workers=2, execute_fn=fake_execute,
                             on_result=seen.append)
    assert len(results) == len(jobs) == len(seen)
    status = {r.job.key: r for r in results}
    for j in jobs:
        r = status[j.key]
        assert r.status == ("done" if j.method == "known" else "failed"), r
    assert status["rlaf_IronSword-v0/boom/seed0"].error == "ValueError: boom"
    assert "exit code 3" in status["rlaf_IronSword-v0/crash/seed1"].error
    assert len(list((tmp_path / "failed").glob("*.txt"))) == 12
    done = job_dir(tmp_path, jobs[0])
    assert is_finished(done) and (done / "sub" / "extra.txt").read_text() == "x"
    recorded = json.loads((done / "job.json").read_text())
    assert recorded["method"] == "known" and recorded["code"]
    # one fresh process per job
    pids = {json.loads((job_dir(tmp_path, j) / "summary.json").read_text())["pid"]
            for j in jobs if j.method == "known"}
    assert len(pids) == 4
    again = run_comparison(jobs, tmp_path, workers=2, execute_fn=fake_execute)
    assert sorted(r.status for r in again).count("skipped") == 4
    assert {r.job for r in again if r.status != "skipped"} == {
        j for j in jobs if j.method != "known"}
    assert [j.key for j in finished_jobs(tmp_path)] == [
        j.key for j in jobs if j.method == "known"]


def test_unfinished_folders_are_replaced(tmp_path: Path) -> None:
    job = Job("rlaf/IronSword-v0", "known", 0, 100)
    d = job_dir(tmp_path, job)
    d.mkdir(parents=True)
    (d / "summary.json").write_text('{"success_rate": 1.0,')  # torn write
    (d / "stale.txt").write_text("old")
    assert not is_finished(d) and pending_jobs(tmp_path, [job]) == [job]
    install(tmp_path, fake_execute(job))
    assert is_finished(d) and not (d / "stale.txt").exists()
    assert pending_jobs(tmp_path, [job]) == []


def test_execute_reports_a_bad_job_without_raising() -> None:
    out = execute(Job("rlaf/IronSword-v0", "no_such_method", 0, 100))
    assert not out.ok and "status 2" in out.error and "no_such_method" in out.error


def test_compare_cli_rejects_mistakes(capsys: pytest.CaptureFixture[str],
                                      tmp_path: Path) -> None:
    for argv in (["--env", "rlaf/IronSwordContinuous-v0"], ["--env", "rlaf/Nope-v0"],
                 ["--env", ENVS[0], "--methods", "known,nope"],
                 ["--env", ENVS[0], "--seeds", "0"]):
        assert cli.main(["compare", *argv, "--out", str(tmp_path)]) == 2
        assert "rlaf: error:" in capsys.readouterr().err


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
    jobs = job_grid(ENVS, METHODS, 2, 4096, 16, extra=["--eval-every", "1024"])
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
    rows = _summary_rows(out / "summary.csv")
    assert [(r["env"], r["method"]) for r in rows] == [(e, m) for e in ENVS for m in METHODS]
    assert (out / "report.md").read_text().count("Mann-Whitney") == len(ENVS)


@pytest.mark.slow
def test_ray_backend_gives_the_local_summary(tmp_path: Path) -> None:
    try:
        import ray
    except ImportError:
        if os.environ.get("CI"):
            raise
        print("skipping: ray is not installed (pip install -e '.[ray]'); CI installs it")
        pytest.skip("ray is not installed (pip install -e '.[ray]')")
    grid = ["compare", "--env", ",".join(ENVS), "--methods", ",".join(METHODS), *TINY,
            "--no-plots"]
    assert cli.main([*grid, "--out", str(tmp_path / "local"), "--workers", "2"]) == 0
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        assert cli.main([*grid, "--out", str(tmp_path / "ray"), "--backend", "ray"]) == 0
    finally:
        ray.shutdown()
    local = _summary_rows(tmp_path / "local" / "summary.csv")
    assert len(local) == len(ENVS) * len(METHODS)
    assert _summary_rows(tmp_path / "ray" / "summary.csv") == local
    for j in job_grid(ENVS, METHODS, 2, 4096):
        a = (tmp_path / "local" / j.key / "metrics.csv").read_text()
        assert (tmp_path / "ray" / j.key / "metrics.csv").read_text() == a
