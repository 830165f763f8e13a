# make run / make test on a fresh machine: both create .venv and install the project first.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: run test lint bench bench-paper chromium clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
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

test: $(STAMP) lint chromium
	$(PY) -m pytest -q

lint: $(STAMP)
	$(VENV)/bin/ruff check .

bench: $(STAMP)
	$(PY) tests/benchmarks/bench_cycle.py
	$(PY) tests/benchmarks/bench_amorph.py
	$(PY) tests/benchmarks/bench_app.py
	$(PY) tests/benchmarks/bench_app.py --split-cores
	$(PY) tests/benchmarks/bench_app.py --realtime-priority 0

bench-paper: $(STAMP)
	$(PY) -m app paper --out runs/paper

clean:
	rm -rf $(VENV) runs .pytest_cache .ruff_cache
