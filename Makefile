# make run / make test on a fresh machine: both create .venv and install the project first.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: run test lint bench bench-paper clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

run: $(STAMP)
	$(PY) -m app experiment static/scenarios/two_sections.toml --out runs/demo

test: $(STAMP) lint
	$(PY) -m pytest -q

lint: $(STAMP)
	$(VENV)/bin/ruff check .

bench: $(STAMP)
	$(PY) tests/benchmarks/bench_cycle.py
	$(PY) tests/benchmarks/bench_amorph.py

bench-paper: $(STAMP)
	$(PY) -m app paper --out runs/paper

clean:
	rm -rf $(VENV) runs .pytest_cache .ruff_cache
