# stiffcast — the two commands for a fresh machine are `make demo` and `make test`.
# Every target creates .venv and installs the project when needed; a stamp file per
# install flavour makes a second call fast when pyproject.toml has not changed.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
PIP    := $(BIN)/python -m pip
PYTEST_ARGS ?=
# the suite on TEST_WORKERS processes (pytest-xdist), each test file on one of them: its
# module fixtures (a rendered recording, an extraction) built once
TEST_WORKERS ?= 2

.PHONY: demo test lint format bench docs clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --quiet --upgrade pip setuptools wheel

MEDIAPIPE := mediapipe==0.10.21

$(VENV)/.stamp-base: pyproject.toml | $(BIN)/python
	$(PIP) install --quiet -e '.[pose]'
	$(PIP) install --quiet --no-deps $(MEDIAPIPE)
	@touch $@

$(VENV)/.stamp-dev: pyproject.toml | $(BIN)/python
	$(PIP) install --quiet -e '.[test,lint,pose,ray,docs,franka,video,view]'
	$(PIP) install --quiet --no-deps $(MEDIAPIPE)
	@touch $@ $(VENV)/.stamp-base

demo: $(VENV)/.stamp-base
	$(BIN)/stiffcast demo

test: $(VENV)/.stamp-dev
	$(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadfile $(PYTEST_ARGS)

lint: $(VENV)/.stamp-dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports

format: $(VENV)/.stamp-dev
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

# the documentation site into site/ (offline; a warning fails the build)
docs: $(VENV)/.stamp-dev
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

bench: $(VENV)/.stamp-base
	@for script in benchmarks/*.py; do echo "== $$script"; $(BIN)/python $$script || exit 1; done

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache *.egg-info site
