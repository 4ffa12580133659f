"""Every bad input of `rlaf train`, `show`, `solve` and `envs` is one line on stderr and exit
status 2, never a traceback; the line says what is wrong (and the run folder is untouched)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from rlaf_learn.cli import main

IRON = "rlaf/IronSword-v0"
KNOWN = ["train", "--env", IRON, "--method", "known", "--steps", "3000", "--envs", "16"]


def _files(tmp: Path) -> dict[str, Path]:
    """Inputs the table refers to by name: a plain file, specs, configs, a folder with no run."""
    (tmp / "file.txt").write_text("not a folder\n")
    (tmp / "gold.ltl").write_text("task t\nprops wood, gold\nformula\n    seq(wood, gold)\n")
    (tmp / "garbage.json").write_text('{"env": "rlaf/IronSword-v0", "meth')
    (tmp / "unknown.json").write_text(json.dumps({"env": IRON, "colour": "red"}))
    (tmp / "types.json").write_text(json.dumps({"env": IRON, "agent": {"lr": "fast"}}))
    (tmp / "list.json").write_text("[1, 2]")
    (tmp / "broken-link").symlink_to(tmp / "nowhere")
    (tmp / "lockdir" / ".rlaf.lock").mkdir(parents=True)
    (tmp / "norun").mkdir()
    (tmp / "norun" / "notes.txt").write_text("mine\n")
    return {p.name: p for p in tmp.iterdir()}


# (argv, a piece of the message); {name} is a path of _files, {tmp} the test's folder.
CASES = [
    # where the run goes
    ([*KNOWN, "--out", "{file.txt}"], "is a file, not a folder"),
    ([*KNOWN, "--out", "{file.txt}/sub"], "a part of the path is a file"),
    ([*KNOWN, "--out", "/proc/x"], "cannot create the run folder /proc/x"),
    ([*KNOWN, "--out", "{broken-link}"], "exists and is not a folder (a broken link?)"),
    ([*KNOWN, "--out", "{lockdir}"], "cannot create the lock file"),
    ([*KNOWN, "--out", "/proc/self"], "not part of an rlaf run"),
    ([*KNOWN, "--out", "{norun}"], "holds files that are not part of an rlaf run (notes.txt)"),
    (["train", "--env", IRON], "needs --out DIR"),
    # values
    ([*KNOWN, "--seed", "-1", "--out", "{tmp}/r"], "seed=-1 (--seed)"),
    ([*KNOWN, "--seed", "1.5", "--out", "{tmp}/r"], "invalid integer value: '1.5'"),
    (["train", "--env", IRON, "--method", "static", "--segments", "0", "--out", "{tmp}/r"],
     "(--segments) must be in"),
    (["train", "--env", IRON, "--method", "dynamic", "--round-segments", "0",
      "--out", "{tmp}/r"], "(--round-segments) must be in"),
    (["train", "--env", IRON, "--method", "dynamic", "--round-steps", "0", "--out", "{tmp}/r"],
     "(--round-steps) must be in"),
    ([*KNOWN, "--eval-every", "0", "--out", "{tmp}/r"], "eval_every=0 (--eval-every)"),
    ([*KNOWN, "--eval-every", "-7", "--out", "{tmp}/r"], "eval_every=-7 (--eval-every)"),
    ([*KNOWN, "--epsilon-decay-steps", "-1", "--out", "{tmp}/r"],
     "(--epsilon-decay-steps) must be >= 0"),
    ([*KNOWN, "--steps", "100000000000000000000000", "--out", "{tmp}/r"], "(--steps) must be in"),
    ([*KNOWN, "--steps", "1e400", "--out", "{tmp}/r"], "--steps: invalid integer"),
    ([*KNOWN, "--lr", "nan", "--out", "{tmp}/r"], "--lr nan: must be a finite number"),
    ([*KNOWN, "--lr", "inf", "--out", "{tmp}/r"], "--lr inf: must be a finite number"),
    ([*KNOWN, "--envs", "abc", "--out", "{tmp}/r"], "argument --envs: invalid integer value"),
    ([*KNOWN, "--checkpoint-seconds", "0", "--out", "{tmp}/r"], "(--checkpoint-seconds)"),
    ([*KNOWN, "--method", "statc", "--out", "{tmp}/r"], "did you mean 'static'"),
    ([*KNOWN, "--segments", "10", "--out", "{tmp}/r"], "--segments is a setting of"),
    ([*KNOWN, "--spec", "{gold.ltl}", "--out", "{tmp}/r"],
     "gold, which rlaf/IronSword-v0 never labels"),
    ([*KNOWN, "--bogus", "--out", "{tmp}/r"], "rlaf train: error: unrecognized arguments"),
    # --config
    (["train", "--config", "{tmp}/missing.json", "--out", "{tmp}/r"], "no such run configuration"),
    (["train", "--config", "{garbage.json}", "--out", "{tmp}/r"], "is damaged (not valid JSON"),
    (["train", "--config", "{unknown.json}", "--out", "{tmp}/r"], "unknown setting colour"),
    (["train", "--config", "{types.json}", "--out", "{tmp}/r"], "agent.lr: expected a finite"),
    (["train", "--config", "{list.json}", "--out", "{tmp}/r"], "expected a JSON object"),
    (["train", "--config", "{norun}", "--out", "{tmp}/r"], "cannot read the run configuration"),
    # --resume
    (["train", "--resume", "{norun}"], "holds no rlaf run (no config.json)"),
    (["train", "--resume", "{tmp}/nowhere"], "is not a folder"),
    (["train", "--resume", "{norun}", "--seed", "3"], "give it alone"),
    # show, solve, envs
    (["show", IRON, "-o", "{file.txt}/x.png"], "cannot write"),
    (["show", IRON, "-o", "{tmp}/x.xyz"], "picture format"),
    (["show", IRON, "-o", "{tmp}/x"], "picture format"),
    (["show", "rlaf/Nope-v0"], "unknown environment 'rlaf/Nope-v0'"),
    (["solve", "rlaf/Nope-v0"], "unknown environment 'rlaf/Nope-v0'"),
    (["solve", IRON, "--spec", "{gold.ltl}"], "gold, which rlaf/IronSword-v0 never labels"),
    (["solve", "rlaf/IronSwordContinuous-v0"], "is continuous"),
    (["solve"], "rlaf solve: error: the following arguments are required: ENV_ID"),
    (["envs", "--bogus"], "rlaf envs: error: unrecognized arguments: --bogus"),
    ([], "rlaf: error: the following arguments are required: COMMAND"),
    (["trian"], "rlaf: error: argument COMMAND: invalid choice: 'trian'"),
]


def rlaf(argv: list[str]) -> int:
    """The exit status of `rlaf ARGV`, whether main returns it or argparse exits with it."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


@pytest.mark.parametrize(("argv", "message"), CASES,
                         ids=[" ".join(a[:1] + a[-3:]) for a, _ in CASES])
def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                          argv: list[str], message: str) -> None:
    paths = {**_files(tmp_path), "tmp": tmp_path}
    argv = [re.sub(r"\{([^}]+)\}", lambda m: str(paths[m.group(1)]), a) for a in argv]
    before = sorted(tmp_path.rglob("*"))
    status = rlaf(argv)
    err = capsys.readouterr().err
    assert status == 2, err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    assert message in err
    assert sorted(tmp_path.rglob("*")) == before  # nothing written, not even a lock file


def test_an_unwritable_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                              monkeypatch: pytest.MonkeyPatch) -> None:
    # Root may write anywhere (CI runs as root), so the refusal is the OS's, simulated.
    locked = tmp_path / "locked"
    real_mkdir = Path.mkdir

    def refuse(self: Path, *args: object, **kwargs: object) -> None:
        if self == locked / "run":
            raise PermissionError(13, "Permission denied", str(self))
        real_mkdir(self, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(Path, "mkdir", refuse)
    assert rlaf([*KNOWN, "--out", str(locked / "run")]) == 2
    err = capsys.readouterr().err
    assert "cannot create the run folder" in err and "Permission denied" in err
    assert len(err.strip().splitlines()) == 1


def test_help_still_works(capsys: pytest.CaptureFixture[str]) -> None:
    assert rlaf(["train", "--help"]) == 0
    out = capsys.readouterr().out
    assert "--overwrite" in out and "--config" in out and "usage:" in out


@pytest.mark.parametrize(("error", "message"), [
    (MemoryError(), "rlaf: error: out of memory"),
    (OSError(28, "No space left on device", "runs/x/metrics.csv"),
     "rlaf: error: runs/x/metrics.csv: No space left on device"),
])
def test_the_machine_refusing_is_one_line_too(monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture[str],
                                              error: BaseException, message: str) -> None:
    import rlaf_learn.cli.envs as cli_envs

    def refuse(rows: object = None) -> list[dict[str, object]]:
        raise error

    monkeypatch.setattr(cli_envs, "env_table", refuse)
    assert rlaf(["envs"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(message) and len(err.strip().splitlines()) == 1
