# Bootstraps a .venv on first use; later runs reuse it (re-installed when pyproject.toml changes).
# cluster (Ray) is in it so make test-slow runs the Ray executor's same-seed test; it adds
# 265 MB and 18 s to a clean install (a fresh venv, pip --no-cache-dir, ray 2.61.0).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test test-slow test-sitl fuzz soak lint bench table clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@$(PY) -m pip install --quiet --disable-pip-version-check --upgrade pip
	@$(PY) -m pip install --quiet --disable-pip-version-check -e '.[test,plots,peer,cluster]'
	@touch $@

demo: $(STAMP)
	@$(PY) -m companion.cli.demo

test: $(STAMP)
	@$(PY) -m ruff check .
	@$(PY) -m pytest -q

test-slow: $(STAMP)
	@$(PY) -m pytest -q -m slow

# Real PX4 and ArduCopter SITL from ../shared/sitl (needs root for PX4's network namespaces);
# says so and succeeds when they are not here.
test-sitl: $(STAMP)
	@$(PY) -m tests.sitl.run_all --out sitl-results

# The long fuzz run (over 100,000 MAVLink frames; make test runs the same tests ~60x shorter).
fuzz: $(STAMP)
	@SCP_FUZZ_SCALE=60 $(PY) -m pytest -q -s tests/fuzz

# 30 minutes of patrol on scp-sim with faults; RSS, CPU, setpoint gaps, planner rate in
# soak-results/ (soak.json, soak.png); fails unless memory stays flat and setpoints keep coming.
soak: $(STAMP)
	@$(PY) -m tests.soak.run_soak --minutes 30 --out soak-results

lint: $(STAMP)
	@$(PY) -m ruff check .

bench: $(STAMP)
	@$(VENV)/bin/scp-bench speed

table: $(STAMP)
	@$(VENV)/bin/scp-bench table --jobs 2 --out results

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .ruff_cache sitl-results soak-results
