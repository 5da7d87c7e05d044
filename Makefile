# make run  : create .venv, install mm_pin, run the main job on the packaged robot
# make test : create .venv if needed, install, lint (ruff, mypy), run the whole test suite
PYTHON ?= $(shell command -v python3.11 2>/dev/null || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test lint bench clean

# The compiled loop (csrc/) is built by the install: a change to it reinstalls.
$(STAMP): pyproject.toml setup.py csrc/closed_loop.cpp
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

# The main job: every controller on the feasible start (the circle entered at rest, within the drives'
# limits), then the paper's own unlimited run beside it.
run: $(STAMP)
	$(BIN)/mm-pin compare --start ramped --out out/ramped --force
	$(BIN)/mm-pin compare --no-limits --out out/paper --force

test: $(STAMP)
	bash scripts/install_chromium.sh
	$(BIN)/ruff check .
	$(BIN)/mypy
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy

clean:
	rm -rf $(VENV) build *.egg-info mm_pin/_closed_loop*.so
