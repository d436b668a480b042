# Quick start: `make run` (the clutter-removal daemon on the default config) and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: venv run test test-all bench diagram clean

venv: $(STAMP)

# Reinstalled only when the pins or the project metadata change.
$(STAMP): requirements.lock pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --disable-pip-version-check -r requirements.lock
	$(BIN)/pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	touch $(STAMP)

run: venv
	$(BIN)/graspcell run --out runs/latest

test: venv
	$(BIN)/python -m pytest -q

test-all: venv
	$(BIN)/python -m pytest -q -m "not hardware"

bench: venv
	$(BIN)/python benchmarks/cycle_overhead.py

diagram: venv
	$(BIN)/graspcell diagram --out docs/pick_cycle.mmd

clean:
	rm -rf $(VENV) runs .pytest_cache
