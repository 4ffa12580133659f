# rlaf: `make demo` runs the main job on a shipped spec, `make test` runs the tests.
# Both set everything up on a fresh machine first.
PY      ?= python3
VENV    ?= .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
REFVENV ?= .venv-ref
# torch is pinned to the CPU build that lies on this machine's disk; a looser
# requirement would pull a multi-GB CUDA build.
TORCH   := torch==2.13.0

.PHONY: setup demo test lint bench reference reproduce clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	@command -v dot >/dev/null 2>&1 || { echo "installing graphviz (dot)"; \
	  (apt-get update -qq && apt-get install -y -qq graphviz >/dev/null) || \
	  echo "warning: could not install graphviz; SVG rendering needs 'dot'"; }
	@test -d $(VENV) || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q $(TORCH)
	$(BIN)/pip install -q -e ".[dev]"
	@touch $(STAMP)

# Ray (`rlaf compare --backend ray`), stable-baselines3 (the SB3 interop of
# tasks/reward_wrapper.py) and MiniGrid (the third-party env of the docs' neural route)
# are optional extras; the tests run them all, so `make test` installs them
# (stable-baselines3 accepts the pinned torch).
RAYSTAMP := $(VENV)/.extras-installed
$(RAYSTAMP): $(STAMP)
	$(BIN)/pip install -q -e ".[dev,ray,sb3,minigrid]"
	@touch $(RAYSTAMP)

# The reference compiler (ltlf2dfa 2.0.0 + MONA) lives in its own venv and is
# driven as a subprocess (tests/reference/): it brings its own `lark` (older
# releases pull in the old `lark-parser`, whose module `lark` shadows ours).
# The mona check runs on every call, so a failed install is retried.
reference: $(REFVENV)/.installed
	@command -v mona >/dev/null 2>&1 || { echo "installing mona"; \
	  (apt-get update -qq && apt-get install -y -qq mona >/dev/null) || \
	  echo "warning: could not install mona; the reference tests skip (and fail under CI)"; }

$(REFVENV)/.installed:
	@test -d $(REFVENV) || $(PY) -m venv $(REFVENV)
	$(REFVENV)/bin/pip install -q ltlf2dfa==2.0.0
	@touch $(REFVENV)/.installed

demo: setup
	$(BIN)/python -m rlaf_learn.demo

test: setup $(RAYSTAMP) reference
	RLAF_REFERENCE_PYTHON=$(abspath $(REFVENV))/bin/python $(BIN)/python -m pytest -q -n 2

lint: setup
	$(BIN)/ruff check rlaf_spec rlaf_learn tests benchmarks
	$(BIN)/mypy

bench: setup reference
	RLAF_REFERENCE_PYTHON=$(abspath $(REFVENV))/bin/python $(BIN)/python benchmarks/compile_bench.py

# The reproduction report docs/results.md and its figures, from real runs.
reproduce: setup
	$(BIN)/python -m rlaf_learn.cli.reproduce --out runs/reproduce --docs docs

clean:
	rm -rf $(VENV) $(REFVENV) build *.egg-info
