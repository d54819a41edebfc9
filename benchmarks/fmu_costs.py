"""What one 1 ms step of each component costs: in-process, in its FMU, and for a minimal FMU of
the same interface; and what fmpy + pythonfmu charge per FMI call and per value. All measured
side by side in this run.

    .venv/bin/python benchmarks/fmu_costs.py [FMU_DIR] [--steps N]

For every FMU (default: build/fmus, built when missing or stale) the table gives, in us per step:

* ``in-process``: the component object stepped through the in-process slave (set inputs, step,
  get outputs), as the in-process engine does;
* ``FMU``: the same through its FMU (fmpy, the master's FmuSlave): set inputs, fmi2DoStep, get
  outputs;
* ``reference``: a minimal straight-line pythonfmu FMU with as many Real inputs and outputs
  (each a plain attribute, ``do_step`` empty), built into a temporary folder by ``pythonfmu
  build``: the floor of any pythonfmu FMU of that interface;
* ``transfer``: FMU - in-process, what running the component as an FMU adds.

Then the per-call and per-value costs of fmi2GetReal / fmi2SetReal through the master's calls
(ctypes, no argtypes, preallocated arrays; one call with one value, one with all the Real ones),
while stepping, on the largest reference FMU (pythonfmu's own binary: every call through its
layer) and on the detector's FMU (our native layer: the direct lane, docs/fmus.md). The plant is
fed hover thrust so it stays in the air.
"""
from __future__ import annotations

import argparse
import ctypes
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from quadfdi.components import component_class
from quadfdi.fmus.build import FMU_NAMES, default_fmu_dir, ensure_fmus
from quadfdi.orchestrator.slaves import InProcessSlave
from quadfdi.orchestrator.slaves.fmu import FmuSlave

DT = 1e-3

_REFERENCE = '''from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class {cls}(Fmi2Slave):
    """{n_in} Real inputs, {n_out} Real outputs, an empty step: the least a pythonfmu FMU does."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for i in range({n_in}):
            setattr(self, f"u{{i}}", 0.0)
            self.register_variable(Real(f"u{{i}}", causality=Fmi2Causality.input))
        for j in range({n_out}):
            setattr(self, f"y{{j}}", 0.0)
            self.register_variable(Real(f"y{{j}}", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        return True
'''


def reference_fmu(n_in: int, n_out: int, folder: Path) -> Path:
    """Build (once per size) the minimal FMU with ``n_in`` inputs and ``n_out`` outputs."""
    cls = f"Ref{n_in}x{n_out}"
    fmu = folder / f"{cls}.fmu"
    if not fmu.exists():
        script = folder / f"{cls}.py"
        script.write_text(_REFERENCE.format(cls=cls, n_in=n_in, n_out=n_out))
        subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d",
                        str(folder)], check=True, capture_output=True, cwd=folder)
    return fmu


def drive(slave, inputs, n: int) -> float:
    """us per step of set inputs + do_step + get outputs, after initialization."""
    idx = list(range(len(slave.input_names)))
    slave.setup(0.0, n * DT)
    slave.set_inputs(idx, inputs)
    slave.enter_initialization()
    slave.exit_initialization()
    t0 = time.perf_counter()
    for k in range(n):
        slave.set_inputs(idx, inputs)
        slave.do_step(k * DT, DT)
        slave.get_all_outputs()
    return (time.perf_counter() - t0) / n * 1e6


def call_costs(path: Path, n: int) -> dict:
    """us per fmi2GetReal / fmi2SetReal call with one value and with all of them, while
    stepping (after one step), through the master's own calls (no argtypes)."""
    s = FmuSlave("ref", path)
    try:
        s.setup(0.0, 1.0)
        s.enter_initialization()
        s.exit_initialization()
        s.do_step(0.0, DT)
        c = s._cp
        out = {}
        for what, vrs, call in (("get", s._out_batches[0][2], s._bare_get["Real"]),
                                ("set", (ctypes.c_uint * len(s._in_vr))(*s._in_vr),
                                 s._bare_set["Real"])):
            for size in (1, len(vrs)):
                vr = (ctypes.c_uint * size)(*vrs[:size])
                val = (ctypes.c_double * size)()
                if what == "set":  # the inputs' present values: the FMU steps on with them
                    s._bare_get["Real"](c, vr, ctypes.c_size_t(size), val)
                count = ctypes.c_size_t(size)
                t0 = time.perf_counter()
                for _ in range(n):
                    call(c, vr, count, val)
                out[(what, size)] = (time.perf_counter() - t0) / n * 1e6
        return out
    finally:
        s.terminate()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("fmu_dir", nargs="?", default=None)
    ap.add_argument("--steps", type=int, default=3000, help="steps per measurement (3000)")
    args = ap.parse_args(argv)
    folder = Path(args.fmu_dir) if args.fmu_dir else default_fmu_dir()
    ensure_fmus(folder)
    n = args.steps
    work = Path(tempfile.mkdtemp(prefix="quadfdi-ref-"))
    try:
        print(f"us per {DT * 1e3:g} ms step (set inputs + step + get outputs), {n} steps each")
        print(f"{'component':<11}{'in/out':>7}{'in-process':>11}{'FMU':>8}{'reference':>10}"
              f"{'transfer':>9}{'FMU/in-proc':>12}")
        largest = (0, 0)
        for name in FMU_NAMES:
            cls = component_class(name)
            inputs = [v.start for v in cls.INPUTS]
            if name == "plant":
                inputs[0:4] = [cls.default_params().hover_thrust] * 4
            if name in ("controller", "detector"):
                inputs[5] = -2.0  # measured altitude at the hover point
            if name == "controller":
                inputs[14] = -2.0
            size = (len(cls.INPUTS), len(cls.OUTPUTS))
            largest = max(largest, size, key=sum)
            fmu = FmuSlave(name, folder / f"{name}.fmu")
            try:
                t_fmu = drive(fmu, inputs, n)
            finally:
                fmu.terminate()
            t_in = drive(InProcessSlave(name, cls), inputs, n)
            ref = FmuSlave("ref", reference_fmu(*size, work))
            try:
                t_ref = drive(ref, [0.0] * size[0], n)
            finally:
                ref.terminate()
            print(f"{name:<11}{f'{size[0]}/{size[1]}':>7}{t_in:11.1f}{t_fmu:8.1f}{t_ref:10.1f}"
                  f"{t_fmu - t_in:9.1f}{t_fmu / t_in:12.2f}")
        for label, path, (n_in, n_out) in (
                ("minimal reference FMU", reference_fmu(*largest, work), largest),
                ("detector FMU (our adapter)", folder / "detector.fmu",
                 (16, 44))):
            costs = call_costs(path, 20 * n)
            g1, gn = costs[("get", 1)], costs[("get", n_out)]
            s1, sn = costs[("set", 1)], costs[("set", n_in)]
            print(f"{label}: fmi2GetReal {g1:.2f} us with 1 value, {gn:.2f} us with {n_out} = "
                  f"{g1 - (gn - g1) / (n_out - 1):.2f} us per call + "
                  f"{(gn - g1) / (n_out - 1) * 1e3:.0f} ns per value; fmi2SetReal {s1:.2f} us with "
                  f"1, {sn:.2f} us with {n_in} = {s1 - (sn - s1) / (n_in - 1):.2f} us per call + "
                  f"{(sn - s1) / (n_in - 1) * 1e3:.0f} ns per value")
    finally:  # the reference FMUs built for the measurement
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
