# make run         : create .venv, install mm_pin, run the main job on the packaged robot
# make test        : create .venv if needed, install, lint (ruff, mypy), run the whole test suite
# make docs        : build the manual (Sphinx, docs/) into docs/_build/html, every warning an error
# make test-latest : the same on a copy of this checkout, with the newest releases instead of constraints.txt
# make constraints : write constraints.txt from .venv (after the suite passed in it)
PYTHON ?= $(shell command -v python3.11 2>/dev/null || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
RUN_STAMP := $(VENV)/.installed-run
DOCS_STAMP := $(VENV)/.installed-docs
# The versions with which the suite last passed, for the install and for the build of the compiled loop.
# CONSTRAINTS= (empty) installs the newest releases instead: that is what test-latest does.
CONSTRAINTS ?= constraints.txt
PINS := $(if $(CONSTRAINTS),-c $(CONSTRAINTS) --build-constraint $(CONSTRAINTS))
LATEST := .latest

.PHONY: run test docs test-latest lint constraints clean

# The compiled loop (csrc/) is built by the install: a change to it reinstalls. `make run` installs mm_pin and
# what it needs at run time only; `make test` adds the dev extras (test tools, the peers drake and mujoco) on top,
# without reinstalling mm_pin (so without rebuilding the compiled loop).
$(RUN_STAMP): pyproject.toml setup.py $(wildcard csrc/*.cpp csrc/*.hpp) $(CONSTRAINTS)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet $(if $(CONSTRAINTS),-c $(CONSTRAINTS)) --upgrade pip setuptools
	$(BIN)/python -m pip install --quiet $(PINS) -e .
	touch $(RUN_STAMP)

$(STAMP): $(RUN_STAMP)
	$(BIN)/python -c "import tomllib; print('\\n'.join(tomllib.load(open('pyproject.toml', 'rb'))['project']['optional-dependencies']['dev']))" > $(VENV)/dev-requirements.txt
	$(BIN)/python -m pip install --quiet $(if $(CONSTRAINTS),-c $(CONSTRAINTS)) -r $(VENV)/dev-requirements.txt
	touch $(STAMP)

$(DOCS_STAMP): $(RUN_STAMP)
	$(BIN)/python -c "import tomllib; print('\\n'.join(tomllib.load(open('pyproject.toml', 'rb'))['project']['optional-dependencies']['docs']))" > $(VENV)/docs-requirements.txt
	$(BIN)/python -m pip install --quiet $(if $(CONSTRAINTS),-c $(CONSTRAINTS)) -r $(VENV)/docs-requirements.txt
	touch $(DOCS_STAMP)

# The manual: the guide (docs/*.md), the validation pages and the API reference generated from the docstrings
# (docs/apigen.py), built from scratch with every warning an error.
docs: $(DOCS_STAMP)
	$(BIN)/python -m sphinx -W --keep-going -E -q -b html docs docs/_build/html
	@echo "the manual is in docs/_build/html/index.html"

# The main job: every controller on the feasible start (the circle entered at rest, within the drives'
# limits), then the paper's own unlimited run beside it.
run: $(RUN_STAMP)
	$(BIN)/mm-pin compare --start ramped --out out/ramped --force
	$(BIN)/mm-pin compare --no-limits --out out/paper --force
	@echo "mm-pin and python with mm_pin are in $(VENV)/bin: 'source $(VENV)/bin/activate' puts them on PATH"

test: $(STAMP)
	bash scripts/install_chromium.sh
	$(BIN)/python -m pip list --format=freeze | grep -iE '^(numpy|scipy|control|pin|slycot|numba|ruff|mypy)=' | tr '\n' ' '; echo
	$(BIN)/ruff check .
	$(BIN)/mypy
	$(BIN)/python -m pytest -q -n auto --dist loadfile

# A copy of the checkout (tracked and untracked files, not ignored ones), so that its own .venv and
# its in-place build of the compiled loop leave this one's alone. On success it writes the versions it
# ran with to .latest/constraints.txt: `cp .latest/constraints.txt constraints.txt` adopts them.
test-latest:
	rm -rf $(LATEST) && mkdir $(LATEST)
	git ls-files -z --cached --others --exclude-standard | tar --null -T - --ignore-failed-read -cf - | tar -xf - -C $(LATEST)
	$(MAKE) -C $(LATEST) test CONSTRAINTS=
	$(MAKE) -C $(LATEST) constraints CONSTRAINTS=
	@echo "test-latest passed; newest versions in $(LATEST)/constraints.txt (diff it with constraints.txt)"

constraints:
	{ echo "# The versions with which 'make test' last passed: $$(date -u +%F), $$($(BIN)/python --version)."; \
	  echo "# Written by 'make constraints'; 'make test' installs and builds with them, 'make test-latest' without."; \
	  $(BIN)/python -m pip freeze --all --exclude-editable | grep -v '^mm_pin'; } > constraints.txt.new
	mv constraints.txt.new constraints.txt

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy

clean:
	rm -rf $(VENV) $(LATEST) build *.egg-info mm_pin/_closed_loop*.so
