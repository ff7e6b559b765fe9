# Gen2Real developer targets. `make setup` once; the others assume .venv exists.
PY := .venv/bin/python

.PHONY: setup lint format test test-smoke test-all bench run

setup:
	bash scripts/setup.sh

lint:
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .

format:
	$(PY) -m ruff format .
	$(PY) -m ruff check --fix .

# Test tiers (markers in pyproject.toml): `test` is plain pytest, which leaves the slow tier out
# (pyproject's addopts: -m "not slow"; what .ci/run runs); `test-smoke` the seconds-long tests of
# imports, config, store, MCAP and cache keys; `test-all` everything (a later -m overrides addopts').
test:
	$(PY) -m pytest -q

test-smoke:
	$(PY) -m pytest -q -m smoke

test-all:
	$(PY) -m pytest -q -m "slow or not slow"

bench:
	.venv/bin/gen2real bench

run:
	.venv/bin/gen2real run 025_mug
