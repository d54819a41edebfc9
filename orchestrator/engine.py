"""Run a scenario file: build the system from its SSD, run the master, write the results.

``engine="inprocess"`` runs every SSD component as a component object in this process
(:class:`.slaves.InProcessSlave`; the component is the registry entry of the source's stem,
``resources/plant.fmu`` -> ``plant``). ``engine="cosim"`` runs each as its FMU through fmpy
(:class:`.fmu_slave.FmuSlave`, located by :func:`.cosim.locate_fmu`); the SSD's parameter sets
and the scenario's parameters become the FMUs' start values. Both give the same time series.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Callable, Mapping, Sequence

from .errors import InputFileError, NotAvailableError, QuadfdiError
from .master import JACOBI, Master, RunResult
from .observers import (Progress, Recorder, Summary, VehicleLost, fault_intervals, fault_of, gust_intervals,
                        write_csv, write_summary)
from .scenario import Scenario, load_scenario
from .ssd import check_connectors

__all__ = ["ENGINES", "build_master", "run_scenario", "format_summary"]

ENGINES = ("inprocess", "cosim")


def build_master(scenario: Scenario, method: str = JACOBI,
                 order: Sequence[str] | None = None, engine: str = "inprocess",
                 fmu_dir: Path | None = None) -> Master:
    """The master for ``scenario``: one slave per SSD element (a component object, or with
    ``engine="cosim"`` its FMU), its parameters, the SSD's connections. The SSD's connectors must
    agree with the component classes."""
    from .slaves import InProcessSlave

    system = scenario.system
    for m in check_connectors(system, scenario.classes, complete=False):
        raise InputFileError(system.file, f"Component[{m.element}].Connector[{m.connector}]",
                             m.in_ssd, f"{m.aspect}: the component class has {m.in_class!r}")
    if engine == "cosim":
        from .cosim import fmu_slaves

        slaves = fmu_slaves(scenario, fmu_dir)
    else:
        # the Params with the SSD's parameter bindings and then the scenario's parameters
        slaves = [InProcessSlave(e.name, scenario.classes[e.name], scenario.params.get(e.name))
                  for e in system.elements]
    try:
        return Master(slaves, system.connections, scenario.step_size, method=method, order=order)
    except ValueError as e:  # a bad method or order: the caller's choice, not a bug
        raise QuadfdiError(str(e)) from None


def run_scenario(path: str | Path, engine: str = "inprocess", out: str | Path | None = None,
                 quiet: bool = False, *,
                 registry: Mapping[str, type] | Callable[[str], type] | None = None,
                 method: str = JACOBI, order: Sequence[str] | None = None,
                 output_interval: int = 1, plots: bool = True,
                 fmu_dir: str | Path | None = None) -> dict:
    """Run the scenario at ``path``; return its summary (see :class:`.observers.Summary`).

    With ``out`` the folder gets ``results.csv`` (outputs every ``output_interval`` steps),
    ``summary.json`` and, with ``plots``, PNG plots. Unless ``quiet``, prints a one-paragraph
    summary. ``registry`` maps SSD source stems to component classes (tests use mocks).
    ``wall_time`` and ``real_time_factor`` measure initialization and stepping only.
    """
    if engine not in ENGINES:
        raise NotAvailableError(f"engine {engine!r} is not allowed: one of {', '.join(ENGINES)}")
    scenario = load_scenario(path, registry)
    master = build_master(scenario, method, order, engine, fmu_dir)

    names = {e.name for e in scenario.system.elements}
    traj = scenario.params.get("trajectory")
    waypoints = _waypoints(traj)
    final = (waypoints[-1][1:] if waypoints else None)
    summary = Summary(fault_of(scenario.events), final)
    observers: list = [summary]
    recorder = None
    if out is not None:  # without files to write, keep no recording
        recorder = Recorder(output_interval=output_interval)
        observers.append(recorder)
    if "plant" in names:
        observers.append(VehicleLost())
    if not quiet and sys.stderr.isatty():
        observers.append(Progress())
    result: RunResult = master.run(scenario.n_steps, scenario.events, observers)

    report = dict(summary.result)
    report["wall_time"] = result.wall_time
    report["real_time_factor"] = (result.stop_time - master.start_time) / result.wall_time \
        if result.wall_time > 0 else None
    report["scenario"] = str(path)
    report["description"] = scenario.description
    report["engine"] = engine
    report["method"] = method
    report["step_size"] = scenario.step_size
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_csv(recorder, out / "results.csv")
        files = ["results.csv", "summary.json"]
        if plots:
            from .plots import write_plots

            written = write_plots(recorder, out, waypoints=waypoints,
                                  faults=fault_intervals(scenario.events, result.stop_time),
                                  gusts=gust_intervals(scenario.params.get("wind"),
                                                       scenario.events, result.stop_time),
                                  title=scenario.description or Path(path).stem)
            files += [p.name for p in written]
        report["files"] = files
        write_summary(report, out / "summary.json")
    if not quiet:
        print(format_summary(report))
    return report


def _waypoints(traj_params) -> list | None:
    if traj_params is None or not hasattr(traj_params, "n_waypoints"):
        return None
    from ..components.trajectory import waypoints

    return waypoints(traj_params)


def _num(x, unit: str, fmt: str = ".3g") -> str:
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) \
        else f"{x:{fmt}} {unit}"


def format_summary(s: dict) -> str:
    """One paragraph: status, fault and its detection, alarms, tracking, speed."""
    parts = [f"{Path(str(s.get('scenario', ''))).name}: {s['status']} at t = "
             f"{s['stop_time']:.3f} s"]
    if s.get("reason"):
        parts[-1] += f" ({s['reason']})"
    if s.get("error"):
        parts[-1] += f" ({s['error']})"
    f = s.get("fault")
    if f:
        d = s.get("detection")
        parts.append(f"rotor {f['rotor']} at alpha = {f['severity']:g} from {f['onset']:g} s, "
                     + (f"detected after {d['delay'] * 1e3:.0f} ms (rotor {d['rotor']})" if d
                        else "not detected"))
    else:
        parts.append("no fault")
    alarms = s.get("alarms") or []
    parts.append(f"{len(alarms)} alarm interval{'s' if len(alarms) != 1 else ''}")
    tr = s.get("tracking") or {}
    parts.append(f"tracking error RMS {_num(tr.get('rms'), 'm')}, max {_num(tr.get('max'), 'm')}, "
                 f"final {_num(tr.get('final'), 'm')}"
                 + (f", max after fault {_num(tr.get('max_after_fault'), 'm')}"
                    if tr.get("max_after_fault") is not None else ""))
    rtf = s.get("real_time_factor")
    parts.append(f"{s.get('steps', 0)} steps in {_num(s.get('wall_time'), 's')} "
                 f"({_num(rtf, 'x real time', '.2f')})")
    return "; ".join(parts) + "."
