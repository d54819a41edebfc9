# make run: set up .venv, install, run the default scenario, write results and plots.
# make test: set up .venv, install with the test extras, run the whole test suite.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
OUT    ?= results/default
SCENARIO ?= ssp/scenarios/square_rotor2_loss.json

.PHONY: run test venv clean fmus

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

run: $(STAMP) fmus
	$(VENV)/bin/quadfdi run $(SCENARIO) --out $(OUT)

test: $(STAMP) fmus
	$(PY) -m pytest

# make fmus: one FMI 2.0 co-simulation FMU per component in build/fmus/, each rebuilt (and
# validated) only when components/ or fmus/ change.
FMU_DIR     := build/fmus
FMU_NAMES   := plant controller detector trajectory wind
FMU_SOURCES := $(wildcard components/*.py) $(wildcard fmus/*.py)

fmus: $(FMU_NAMES:%=$(FMU_DIR)/%.fmu)

$(FMU_DIR)/%.fmu: $(STAMP) $(FMU_SOURCES)
	$(PY) -m quadfdi.fmus.build --out $(FMU_DIR) $*

# make ssp: the system (SystemStructure.ssd, the .ssv parameter sets) and the FMUs in one SSP
# archive, build/quadfdi.ssp.
.PHONY: ssp
ssp: $(STAMP) fmus
	$(PY) -m quadfdi.orchestrator.ssp

clean:
	rm -rf build results .pytest_cache
