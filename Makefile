# make run: set up .venv, install, run the default scenario, write results and plots.
# make test: set up .venv, install with the test extras, run the whole test suite.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
OUT    ?= results/default
SCENARIO ?= ssp/scenarios/square_rotor2_loss.json

.PHONY: run test venv clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

run: $(STAMP)
	$(VENV)/bin/quadfdi run $(SCENARIO) --out $(OUT)

test: $(STAMP)
	$(PY) -m pytest

clean:
	rm -rf build results .pytest_cache
