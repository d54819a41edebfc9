"""Each FMU's size, instantiation time and the cost of one doStep, measured side by side.

    .venv/bin/python benchmarks/fmu_costs.py [FMU_DIR]

For every FMU (default: build/fmus, built when missing or stale): the file size; the time to load,
instantiate and initialize it (fmpy, through the master's FmuSlave); and per 1 ms step the cost of
set inputs + fmi2DoStep + get outputs, next to the same component stepped in-process, with the
ratio. The plant is fed hover thrust so it stays in the air.
"""
import sys
import time
from pathlib import Path

from quadfdi.components import component_class
from quadfdi.fmus.build import FMU_NAMES, default_fmu_dir, ensure_fmus
from quadfdi.orchestrator.slaves import InProcessSlave
from quadfdi.orchestrator.slaves.fmu import FmuSlave

N = 3000
DT = 1e-3


def drive(slave, inputs):
    idx = list(range(len(slave.input_names)))
    slave.setup(0.0, N * DT)
    slave.set_inputs(idx, inputs)
    slave.enter_initialization()
    slave.exit_initialization()
    t0 = time.perf_counter()
    for k in range(N):
        slave.set_inputs(idx, inputs)
        slave.do_step(k * DT, DT)
        slave.get_all_outputs()
    return (time.perf_counter() - t0) / N


def main(argv):
    folder = Path(argv[1]) if len(argv) > 1 else default_fmu_dir()
    ensure_fmus(folder)
    print(f"{'FMU':<11} {'size KiB':>8} {'instantiate ms':>14} {'FMU step us':>11} "
          f"{'in-process us':>13} {'ratio':>6}")
    for name in FMU_NAMES:
        path = folder / f"{name}.fmu"
        cls = component_class(name)
        inputs = [v.start for v in cls.INPUTS]
        if name == "plant":
            inputs[0:4] = [cls.default_params().hover_thrust] * 4
        if name in ("controller", "detector"):
            inputs[5] = -2.0  # measured altitude at the hover point
        if name == "controller":
            inputs[14] = -2.0
        t0 = time.perf_counter()
        fmu = FmuSlave(name, path)
        fmu.setup(0.0, 1.0)
        fmu.enter_initialization()
        fmu.exit_initialization()
        t_inst = time.perf_counter() - t0
        fmu.terminate()
        fmu = FmuSlave(name, path)
        try:
            t_fmu = drive(fmu, inputs)
        finally:
            fmu.terminate()
        t_in = drive(InProcessSlave(name, cls), inputs)
        print(f"{name:<11} {path.stat().st_size / 1024:8.0f} {t_inst * 1e3:14.1f} "
              f"{t_fmu * 1e6:11.1f} {t_in * 1e6:13.1f} {t_fmu / t_in:6.2f}")


if __name__ == "__main__":
    main(sys.argv)
