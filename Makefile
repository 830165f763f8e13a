# make run / make test on a fresh machine: both create .venv and install the project first.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: run test lint bench bench-check readme readme-check bench-paper bench-compare bench-faults bench-twin soak-twin chromium libusb clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test,realsense,dynamixel,cosserat,recording,dataset,cluster]'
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
test: $(STAMP) lint readme-check chromium libusb
	$(PY) -m tests.suite

lint: $(STAMP)
	$(VENV)/bin/ruff check .

# The regression gate (< 60 s): figures in bd against tests/benchmarks/baseline.json; exits 1
# naming what regressed. UPDATE=1 writes the baseline (an accepted regression: say why in the
# commit).
bench-check: $(STAMP)
	$(PY) tests/benchmarks/bench_check.py $(if $(UPDATE),--update)

# The README's measured blocks, from tests/benchmarks/results/*.json (never typed by hand).
readme: $(STAMP)
	$(PY) tests/benchmarks/readme_tables.py write

readme-check: $(STAMP)
	$(PY) tests/benchmarks/readme_tables.py check

bench: $(STAMP)
	$(PY) tests/benchmarks/bench_cycle.py
	$(PY) tests/benchmarks/bench_amorph.py
	$(PY) tests/benchmarks/bench_plant.py
	$(PY) tests/benchmarks/bench_app.py
	$(PY) tests/benchmarks/bench_mcap.py
	$(PY) tests/benchmarks/bench_sweep.py
	$(PY) tests/benchmarks/bench_tapered.py
	$(PY) tests/benchmarks/bench_tapered.py --profile realistic
	$(PY) tests/benchmarks/bench_tapered.py --profile niti --references 10
	$(PY) tests/benchmarks/bench_markerless.py
	$(PY) tests/benchmarks/bench_markerless_loop.py
	$(PY) tests/benchmarks/bench_markerless_loop.py --profile realistic --references 10
	$(PY) tests/benchmarks/bench_markerless_tasks.py
	$(PY) tests/benchmarks/bench_identify.py
	$(PY) tests/benchmarks/bench_identified_model.py
	$(PY) tests/benchmarks/bench_app.py --split-cores
	$(PY) tests/benchmarks/bench_app.py --realtime-priority 0

bench-faults: $(STAMP)
	$(PY) tests/benchmarks/bench_faults.py

bench-twin: $(STAMP)
	$(PY) tests/benchmarks/bench_twin.py

soak-twin: $(STAMP) chromium
	$(PY) tests/benchmarks/soak_twin_app.py --minutes 10

# Each keeps its figures as a result file (tests/benchmarks/results/), a run that did not
# converge included: `make readme` writes the README's tables from them.
bench-paper: $(STAMP)
	-$(PY) -m app paper --out runs/paper
	$(PY) tests/benchmarks/readme_tables.py record paper_ideal runs/paper/summary.json
	-$(PY) -m app paper --profile realistic --out runs/paper_realistic
	$(PY) tests/benchmarks/readme_tables.py record paper_realistic runs/paper_realistic/summary.json

bench-compare: $(STAMP)
	-$(PY) -m app compare --out runs/compare
	$(PY) tests/benchmarks/readme_tables.py record compare runs/compare/summary.json

clean:
	rm -rf $(VENV) runs .pytest_cache .ruff_cache
