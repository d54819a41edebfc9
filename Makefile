# make run: set up .venv, install, build the FMUs, run the default scenario, write results and plots.
# make test: set up .venv, install with the test extras, build the FMUs, run the whole test suite.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
QUADFDI := $(VENV)/bin/quadfdi
STAMP  := $(VENV)/.installed
OUT    ?= results/default
SCENARIO ?= ssp/scenarios/square_rotor2_loss.json

.PHONY: run test venv clean fmus ssp bytecode

# the installation also compiles the components' C twins (components/_native*.c) and the
# master's kernel (orchestrator/_kernel.c): a changed source installs again
$(STAMP): pyproject.toml components/_native.c components/_native.h \
          components/_native_controller.c components/_native_arith.h components/_native_rates.h \
          components/_native_fault_laws.h \
          components/_native_fault_laws.c orchestrator/_kernel.c
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

# the project's modules compiled to bytecode (__pycache__/), as a regular pip install does; an
# editable one does not, and with PYTHONDONTWRITEBYTECODE set no run writes them either, so every
# process compiled them again from source at its start (0.1-0.19 s of a `quadfdi run`); compileall
# only recompiles the files changed since
bytecode: $(STAMP)
	$(PY) -m compileall -q components orchestrator fmus

run: $(STAMP) bytecode fmus
	$(QUADFDI) run $(SCENARIO) --out $(OUT)

test: $(STAMP) bytecode fmus
	$(PY) -m pytest

# make fmus: one FMI 2.0 co-simulation FMU per registered component in build/fmus/; quadfdi build
# rebuilds only those whose sources (components/, fmus/) changed. The system's C compiler ($CC,
# cc, gcc or clang) builds their native layer (fmus/native/); without one, a warning.
fmus: $(STAMP)
	$(QUADFDI) build --out build/fmus

# make ssp: the system (SystemStructure.ssd, the .ssv parameter sets) and the FMUs in one SSP
# archive, build/quadfdi.ssp.
ssp: fmus
	$(QUADFDI) ssp --fmu-dir build/fmus --out build/quadfdi.ssp

clean:
	rm -rf build results .pytest_cache
