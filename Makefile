# Gen2Real developer targets. `make setup` once; the others assume .venv exists.
PY := .venv/bin/python

.PHONY: setup lint format test test-fast bench run

setup:
	bash scripts/setup.sh

lint:
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .

format:
	$(PY) -m ruff format .
	$(PY) -m ruff check --fix .

test:
	$(PY) -m pytest -q

test-fast:
	$(PY) -m pytest -q -m "not slow"

bench:
	.venv/bin/gen2real bench

run:
	.venv/bin/gen2real run 025_mug
