"""Drive one FMU with fmpy alone: this module imports neither the project nor numpy.

Used in-process by the FMU tests and, as a script, in a fresh virtual environment that has only
fmpy and the FMU's requirements (``python fmu_driver.py JOB.json RESULT.json``). A job is
``{"runs": [{"fmu", "parameters", "inputs", "n_steps", "dt"}]}``; the result holds, per run, every
output at t = 0 (after initialization) and after each step, the statuses and the log.

Protocol of :func:`run` (the same as the in-process reference in ``fmu_cases.py``)::

    instantiate(loggingOn) ; set parameters ; setupExperiment(0) ; enterInitializationMode
    set inputs[k=0] ; exitInitializationMode ; record outputs
    for k in 0 .. n_steps - 1: set inputs[k] ; doStep(k dt, dt) ; record outputs
"""
from __future__ import annotations

import importlib.util
import json
import sys
import tempfile
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, calloc, fmi2CallbackAllocateMemoryTYPE,
                       fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE, free)

__all__ = ["Fmu", "run", "status_of"]

OK, WARNING, DISCARD, ERROR, FATAL = range(5)


def status_of(call, *args) -> int:
    """Call an fmpy method and return the FMI status instead of raising on it."""
    try:
        call(*args)
    except FMICallException as e:
        return e.status
    return OK


class Fmu:
    """One instance of an FMU, its variables by name, and the messages it logged."""

    def __init__(self, path: str | Path, instance_name: str = "fmu", logging: bool = True,
                 unzipdir: str | Path | None = None):
        path = Path(path)
        self.md = read_model_description(str(path))
        if path.is_dir():
            self.dir = path
        else:
            self.dir = Path(extract(str(path), unzipdir=str(unzipdir) if unzipdir else
                                    tempfile.mkdtemp(prefix=f"{path.stem}_")))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.outputs = [v.name for v in self.md.modelVariables if v.causality == "output"]
        self.log: list[tuple[int, str, str]] = []

        def logger(env, instance, status, category, message):
            self.log.append((status, (category or b"").decode(), (message or b"").decode()))

        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=str(self.dir),
                               modelIdentifier=self.md.coSimulation.modelIdentifier,
                               instanceName=instance_name)
        self.slave.instantiate(callbacks=self._callbacks, loggingOn=logging)

    def set(self, values: dict) -> None:
        """Set variables by name (Real and Integer, batched per type)."""
        reals = [(self.vars[n].valueReference, float(v)) for n, v in values.items()
                 if self.vars[n].type == "Real"]
        ints = [(self.vars[n].valueReference, int(v)) for n, v in values.items()
                if self.vars[n].type == "Integer"]
        if reals:
            self.slave.setReal([r for r, _ in reals], [v for _, v in reals])
        if ints:
            self.slave.setInteger([r for r, _ in ints], [v for _, v in ints])

    def get(self, names) -> list:
        """Values of the named variables, in that order (floats and ints)."""
        out = {}
        reals = [n for n in names if self.vars[n].type == "Real"]
        ints = [n for n in names if self.vars[n].type == "Integer"]
        if reals:
            out.update(zip(reals, self.slave.getReal([self.vars[n].valueReference
                                                      for n in reals])))
        if ints:
            out.update(zip(ints, self.slave.getInteger([self.vars[n].valueReference
                                                        for n in ints])))
        return [out[n] for n in names]

    def initialize(self, parameters: dict, inputs: dict) -> int:
        """Parameters, setup, inputs, exit initialization; the status of the last call."""
        self.set(parameters)
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        self.set(inputs)
        return status_of(self.slave.exitInitializationMode)

    def step(self, t: float, dt: float) -> int:
        return status_of(self.slave.doStep, t, dt)

    def messages(self) -> str:
        return "\n".join(m for _, _, m in self.log)

    def free(self) -> None:
        status_of(self.slave.terminate)
        self.slave.freeInstance()


def _inputs_at(inputs: dict, k: int) -> dict:
    return {name: values[k] for name, values in inputs.items()}


def record(fmu: Fmu, series: dict) -> None:
    for name, value in zip(fmu.outputs, fmu.get(fmu.outputs)):
        series[name].append(value)


def run(path, parameters: dict, inputs: dict, n_steps: int, dt: float,
        instance_name: str = "fmu") -> dict:
    """Outputs ``{name: [y(0), y(dt), ...]}`` of one FMU run (see the module docstring)."""
    fmu = Fmu(path, instance_name)
    series = {name: [] for name in fmu.outputs}
    status = fmu.initialize(parameters, _inputs_at(inputs, 0))
    if status != OK:
        raise RuntimeError(f"{path}: fmi2ExitInitializationMode -> {status}\n{fmu.messages()}")
    record(fmu, series)
    for k in range(n_steps):
        fmu.set(_inputs_at(inputs, k))
        status = fmu.step(k * dt, dt)
        if status != OK:
            raise RuntimeError(f"{path}: fmi2DoStep at step {k} -> {status}\n{fmu.messages()}")
        record(fmu, series)
    fmu.free()
    return series


def main(job_file: str, result_file: str) -> None:
    job = json.loads(Path(job_file).read_text())
    results = [run(r["fmu"], r["parameters"], r["inputs"], r["n_steps"], r["dt"])
               for r in job["runs"]]
    loaded = sorted(m for m in sys.modules if m == "quadfdi" or m.startswith("quadfdi."))
    Path(result_file).write_text(json.dumps({
        "runs": results, "project_modules": loaded, "python": sys.executable,
        "project_importable": importlib.util.find_spec("quadfdi") is not None}))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
