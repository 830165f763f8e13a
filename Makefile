# make run / make test on a fresh machine: both create .venv and install the project first.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: run test lint bench bench-paper bench-faults bench-twin soak-twin chromium libusb clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test,realsense,dynamixel,cosserat,recording,cluster]'
	touch $(STAMP)

run: $(STAMP)
	$(PY) -m app

# The browser tests drive Debian's chromium (no browser download): install it when missing.
chromium:
	@command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ]; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; \
	  else \
	    echo "the browser tests need Debian's chromium: sudo apt-get install chromium"; exit 1; \
	  fi; }

# pyrealsense2 links the system's libusb-1.0 (Debian: libusb-1.0-0).
libusb:
	@ldconfig -p | grep -q 'libusb-1.0.so.0' || { \
	  if [ "$$(id -u)" = 0 ]; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0; \
	  else \
	    echo "pyrealsense2 needs libusb-1.0: sudo apt-get install libusb-1.0-0"; exit 1; \
	  fi; }

# The timed tests in the foreground, the sim_clock ones beside them at a low priority (tests/suite.py).
test: $(STAMP) lint chromium libusb
	$(PY) -m tests.suite

lint: $(STAMP)
	$(VENV)/bin/ruff check .

bench: $(STAMP)
	$(PY) tests/benchmarks/bench_cycle.py
	$(PY) tests/benchmarks/bench_amorph.py
	$(PY) tests/benchmarks/bench_plant.py
	$(PY) tests/benchmarks/bench_app.py
	$(PY) tests/benchmarks/bench_mcap.py
	$(PY) tests/benchmarks/bench_sweep.py
	$(PY) tests/benchmarks/bench_tapered.py
	$(PY) tests/benchmarks/bench_tapered.py --profile realistic
	$(PY) tests/benchmarks/bench_markerless.py
	$(PY) tests/benchmarks/bench_markerless_loop.py
	$(PY) tests/benchmarks/bench_markerless_loop.py --profile realistic --references 10
	$(PY) tests/benchmarks/bench_markerless_tasks.py
	$(PY) tests/benchmarks/bench_app.py --split-cores
	$(PY) tests/benchmarks/bench_app.py --realtime-priority 0

bench-faults: $(STAMP)
	$(PY) tests/benchmarks/bench_faults.py

bench-twin: $(STAMP)
	$(PY) tests/benchmarks/bench_twin.py

soak-twin: $(STAMP) chromium
	$(PY) tests/benchmarks/soak_twin_app.py --minutes 10

bench-paper: $(STAMP)
	$(PY) -m app paper --out runs/paper
	$(PY) -m app paper --profile realistic --out runs/paper_realistic

clean:
	rm -rf $(VENV) runs .pytest_cache .ruff_cache
