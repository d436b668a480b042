# Quick start: `make run` (the clutter-removal daemon on the default config) and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: venv sysdeps run test test-all bench diagram clean

venv: sysdeps $(STAMP)

# pyrealsense2 (graspcell[real], and the suite's camera tests) loads the system's libusb-1.0.
# Checked each time (milliseconds); installed only where it is missing and apt can (as root).
sysdeps:
	@ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0' || \
	  { command -v apt-get >/dev/null && [ "$$(id -u)" = 0 ] && \
	    (apt-get update -qq && apt-get install -y -qq libusb-1.0-0 >/dev/null); } || \
	  echo "make: libusb-1.0 missing: install it (Debian: apt-get install libusb-1.0-0) for pyrealsense2" >&2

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
