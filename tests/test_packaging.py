"""The wheel works outside the repo: built from the source tree, installed into a
fresh venv, run from an unrelated folder, it checks a shipped spec by task name
and by path and trains a shipped env.

Offline and fast: the temporary venv gets its dependencies (numpy, torch,
gymnasium, ...) from the running interpreter's site-packages through a
``.pth`` file, and the wheel is installed with ``--no-deps``.
"""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from rlaf_learn.cli import main
from rlaf_spec.shipped import shipped_tasks

ROOT = Path(__file__).resolve().parent.parent
#: What the wheel is built from (pyproject's readme is README.md).
SOURCES = ("pyproject.toml", "README.md", "rlaf_spec", "rlaf_learn", "specs", "grammars")


def _run(argv: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    done = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"{argv}\nstdout:\n{done.stdout}\nstderr:\n{done.stderr}"
    return done


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, str]]:
    """A venv with the wheel installed, and an environment that sees nothing of the repo."""
    tmp = tmp_path_factory.mktemp("packaging")
    # A copy of the source tree (symlinks kept), so the build leaves nothing in the checkout.
    src = tmp / "src"
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, symlinks=True,
                            ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            src.mkdir(exist_ok=True)
            shutil.copy2(ROOT / name, src / name)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["PYTHONNOUSERSITE"] = "1"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
          "-w", str(tmp / "dist"), str(src)], tmp, env)
    (wheel,) = (tmp / "dist").glob("rlaf-*.whl")

    venv = tmp / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp, env)
    python = venv / "bin" / "python"
    purelib = _run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                   tmp, env).stdout.strip()
    _run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q", "--no-deps",
          "--no-build-isolation", "--no-index", str(wheel)], tmp, env)
    # Then the dependencies, from wherever the running interpreter has them (after
    # the install, so pip never sees a development install of rlaf there): a plain
    # path in a .pth goes on sys.path after the venv's own site-packages, and the
    # .pth files inside it are not run.
    deps = [p for p in dict.fromkeys(site.getsitepackages()) if Path(p).is_dir()]
    Path(purelib, "rlaf_test_deps.pth").write_text("\n".join(deps) + "\n")
    return venv, env


def test_wheel_holds_specs_and_grammars() -> None:
    names = {p.name for p in (ROOT / "specs").glob("*.ltl")}
    assert {p.name for p in (ROOT / "rlaf_spec" / "specs").glob("*.ltl")} == names


def test_installed_rlaf_outside_the_repo(installed: tuple[Path, dict[str, str]],
                                         tmp_path: Path) -> None:
    """The wheel's contents; then the installed `rlaf` from an unrelated folder."""
    venv, env = installed
    # One test, so that under pytest-xdist a single worker builds the wheel.
    (wheel,) = (venv.parent / "dist").glob("rlaf-*.whl")
    files = set(zipfile.ZipFile(wheel).namelist())
    for p in (ROOT / "specs").glob("*.ltl"):
        assert f"rlaf_spec/specs/{p.name}" in files
    assert {"rlaf_spec/grammars/ltlf.lark", "rlaf_spec/grammars/spec.lark"} <= files
    for pkg in ("cli", "envs", "tasks", "agents", "feedback", "methods", "experiments"):
        assert f"rlaf_learn/{pkg}/__init__.py" in files, pkg

    rlaf = str(venv / "bin" / "rlaf")
    where = _run([str(venv / "bin" / "python"), "-c",
                  "import rlaf_spec, rlaf_learn; print(rlaf_spec.__file__, rlaf_learn.__file__)"],
                 tmp_path, env).stdout.split()
    for f in where:  # the installed copy, not the checkout
        assert Path(f).resolve().is_relative_to(venv.resolve()), f

    by_name = _run([rlaf, "check", "dungeon_quest"], tmp_path, env).stdout
    assert by_name.startswith("dungeon_quest: ok") and "states:       7" in by_name

    spec = tmp_path / "mine.ltl"
    spec.write_text((ROOT / "specs" / "iron_sword.ltl").read_text())
    assert _run([rlaf, "check", "mine.ltl"], tmp_path, env).stdout.startswith("iron_sword: ok")

    _run([rlaf, "train", "--env", "rlaf/IronSword-v0", "--method", "known", "--steps", "20000",
          "--envs", "16", "--out", "run"], tmp_path, env)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["env"] == "rlaf/IronSword-v0" and summary["env_steps"] >= 20000


def test_task_names_on_the_command_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    """A bare name is a shipped task unless a file of that name exists; an unknown
    name is a one-line argument error that lists the shipped tasks."""
    monkeypatch.chdir(tmp_path)
    assert main(["check", "iron_sword"]) == 0
    assert capsys.readouterr().out.startswith("iron_sword: ok")

    (tmp_path / "iron_sword").write_text((ROOT / "specs" / "dungeon_quest.ltl").read_text())
    assert main(["check", "iron_sword"]) == 0  # the file in the working folder wins
    assert capsys.readouterr().out.startswith("dungeon_quest: ok")

    status: int | str | None
    try:
        status = main(["check", "iron_swrod"])
    except SystemExit as exc:  # argparse's own exit, where the dispatcher lets it through
        status = exc.code
    assert status == 2
    err = capsys.readouterr().err
    assert "no shipped task" in err and ", ".join(shipped_tasks()) in err
    assert "Traceback" not in err
