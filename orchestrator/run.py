"""Run a scenario: build the system from its SSD, run the master, write the results.

Call order of a run (:func:`run_scenario`)::

    load_scenario(path)                   scenario + system (SSD, parameter sets), all checked
    prepare_fmus(...)                     cosim: build the project's FMUs that are missing/stale
    build_master(scenario, engine)        one slave per SSD element, wired by the SSD
    master.run(n_steps, events, observers)  Summary, Recorder, CsvStream, VehicleLost, Progress
                                          observe (CsvStream writes results.csv as it goes)
    write_summary / write_plots into ``out``   (also after a failed or lost run)

``engine="inprocess"`` runs every project component as a component object in this process
(:class:`.slaves.InProcessSlave`; the component is the registry entry of the source's stem,
``resources/plant.fmu`` -> ``plant``, or the one a project FMU was built from).
``engine="cosim"`` runs each as its FMU through fmpy (:class:`.slaves.fmu.FmuSlave`, located by
:func:`.slaves.locate.locate_fmu`); the SSD's parameter sets and the scenario's parameters
become the FMUs' start values. Both give the same time series. A foreign FMU (one the project
did not build) runs as an FMU with either engine: ``inprocess`` then means "our components in
this process, beside the foreign FMUs".

The results fit the system: with the quadrotor's ``plant`` or ``detector`` its summary
(:class:`.observers.Summary`: fault, detection, alarms, tracking) and plots
(:func:`.plots.write_plots`); any other system gets the statistics of its recorded outputs
(:class:`.observers.SignalSummary`) and one plot panel per output
(:func:`.plots.write_signal_plots`). ``record`` (or the scenario's ``record``) chooses the
outputs recorded, summarized and plotted. Nothing here prints: ``quadfdi run``
(:func:`command`) prints the summary.
"""
from __future__ import annotations

import contextlib
import sys
from pathlib import Path
from typing import Callable, Mapping, Sequence

from .errors import (InputFileError, NotAvailableError, OutputFolderError, QuadfdiError,
                     folder_errors)
from .master import GAUSS_SEIDEL, JACOBI, Master, RunResult
from .observers import (CsvStream, Progress, Recorder, SignalSummary, Summary, VehicleLost,
                        fault_intervals, fault_of, gust_intervals, write_summary)
from .paths import SCENARIO_DIR, resolve, shipped
from .scenario import Scenario, check_record, check_system, connector_problems, load_scenario
from .text import fmt

__all__ = ["ENGINES", "build_master", "prepare_fmus", "run_scenario", "format_summary",
           "check_scenarios", "is_quadrotor", "create_command_parser", "create_check_parser"]

ENGINES = ("inprocess", "cosim")
EXIT_OK, EXIT_FAILED, EXIT_INPUT, EXIT_CRASHED = 0, 1, 2, 3
_SHOWN = 4  # recorded outputs named in the printed summary of a system that is no quadrotor
_STATUS_EXIT = {"completed": EXIT_OK, "failed": EXIT_FAILED, "crashed": EXIT_CRASHED}


def prepare_fmus(scenario: Scenario, fmu_dir: Path | None = None) -> list[Path]:
    """Build the project's FMUs that the scenario's system takes from the build folder and that
    are missing or older than the sources; returns those built."""
    from ..fmus.build import ensure_fmus
    from .slaves.locate import project_fmus

    wanted = project_fmus(scenario.system, fmu_dir)
    if not wanted:
        return []
    folder = next(iter(wanted.values())).parent
    return ensure_fmus(folder, list(wanted))


def build_master(scenario: Scenario, method: str = JACOBI,
                 order: Sequence[str] | None = None, engine: str = "inprocess",
                 fmu_dir: Path | None = None) -> Master:
    """The master for ``scenario``: one slave per SSD element (a project component object, or
    with ``engine="cosim"`` its FMU; a foreign FMU as an FMU with either engine), its
    parameters, the SSD's connections. The SSD's connectors must agree with the components'
    variables (:func:`.scenario.check_system`)."""
    from .slaves import InProcessSlave
    from .slaves.locate import fmu_slave, locate_fmu

    check_system(scenario)
    system = scenario.system
    foreign = getattr(scenario, "fmus", None) or {}

    def as_fmu(e) -> bool:
        return engine == "cosim" or e.name in foreign

    for e in system.elements:  # every file first: a missing one is a bad input, not a failure
        if as_fmu(e) and e.name not in foreign:
            locate_fmu(system, e, fmu_dir)
    slaves = []
    try:
        for e in system.elements:
            if as_fmu(e):
                slaves.append(fmu_slave(scenario, e, fmu_dir))
            else:
                # the Params with the SSD's parameter bindings and then the scenario's parameters
                slaves.append(InProcessSlave(e.name, scenario.classes[e.name],
                                             scenario.params.get(e.name)))
    except BaseException:
        for s in slaves:
            s.terminate()
        raise
    try:
        return Master(slaves, system.connections, scenario.step_size, method=method, order=order,
                      step_factors=getattr(scenario, "step_factors", None))
    except ValueError as e:  # a bad method or order: the caller's choice, not a bug
        for s in slaves:
            s.terminate()
        raise QuadfdiError(str(e)) from None


def is_quadrotor(scenario: Scenario) -> bool:
    """The system has the quadrotor's ``plant`` or its ``detector`` (the closed loop, with any
    controller, or the open loop of plant, trajectory and wind): it gets the quadrotor's summary
    and plots."""
    names = {e.name for e in scenario.system.elements}
    return bool({"plant", "detector"} & names)


def run_scenario(path: str | Path, engine: str = "inprocess", out: str | Path | None = None,
                 quiet: bool = False, *,
                 registry: Mapping[str, type] | Callable[[str], type] | None = None,
                 method: str = JACOBI, order: Sequence[str] | None = None,
                 output_interval: int = 1, plots: bool = True,
                 fmu_dir: str | Path | None = None,
                 record: Sequence[str] | None = None) -> dict:
    """Run the scenario at ``path``; return its summary (see :class:`.observers.Summary`, or
    for a system that is not the quadrotor :class:`.observers.SignalSummary`).

    With ``out`` the folder gets ``results.csv`` (outputs every ``output_interval`` steps),
    ``summary.json`` and, with ``plots``, PNG plots. Unless ``quiet``, a progress bar is drawn
    on a terminal. ``registry`` maps SSD source stems to component classes (tests use mocks).
    ``record``: the ``component.output`` names to record, summarize and plot (default the
    scenario's ``record``, else every output). ``wall_time`` and ``real_time_factor`` measure
    initialization and stepping only.
    """
    if engine not in ENGINES:
        raise NotAvailableError(f"engine {engine!r} is not allowed: one of {', '.join(ENGINES)}")
    scenario = load_scenario(path, registry)
    if record is not None:
        record = check_record("--record", "record", list(record), scenario.tables)
    else:
        record = scenario.record
    fmu_dir = Path(fmu_dir) if fmu_dir is not None else None
    if engine == "cosim":
        prepare_fmus(scenario, fmu_dir)
    master = build_master(scenario, method, order, engine, fmu_dir)

    names = {e.name for e in scenario.system.elements}
    quadrotor = is_quadrotor(scenario)
    traj = scenario.params.get("trajectory")
    waypoints = _waypoints(traj)
    final = (waypoints[-1][1:] if waypoints else None)
    summary = Summary(fault_of(scenario.events), final) if quadrotor else None
    signals = SignalSummary(record) if not quadrotor or record is not None else None
    observers: list = [o for o in (summary, signals) if o is not None]
    if out is not None:
        out = Path(out)
        with folder_errors(out, "cannot create the output folder"):
            out.mkdir(parents=True, exist_ok=True)
    # the quadrotor's plots are drawn by a helper process that imports matplotlib while the
    # master steps (:mod:`.plot_process`) and reads the recording from memory it shares with
    # the recorder; without it they are drawn here after the run
    helper = None
    if out is not None and plots and quadrotor:
        from .plot_process import PlotProcess, worth_it

        start = master.start_time  # the figures are built while the master steps
        layout = dict(title=_title(scenario, path),
                      span=(start, start + scenario.n_steps * scenario.step_size))
        helper = PlotProcess(layout) if worth_it() else None
    recorder = stream = None
    try:  # from here on the helper is closed whatever happens
        if out is not None:  # without files to write, keep no recording
            recorder = Recorder(record, output_interval=output_interval,
                                allocate=None if helper is None else helper.allocate)
            stream = CsvStream(recorder, out / "results.csv")  # written while the master steps
            observers += [recorder, stream]
        if helper is not None:
            from .plot_process import EarlyDrawing, early_worth_it

            if early_worth_it():  # the figures' part under the data, drawn early
                from .plots import columns_used

                observers.append(EarlyDrawing(helper, recorder, columns_used(),
                                              lambda stop: _plot_job(scenario, path,
                                                                     waypoints, stop)))
        if "plant" in names:
            observers.append(VehicleLost())
        if not quiet and sys.stderr.isatty():
            observers.append(Progress())
        result: RunResult = master.run(scenario.n_steps, scenario.events, observers)
        return _finish(path, out, plots, scenario, result, master, engine, method, summary,
                       signals, recorder, stream, quadrotor, waypoints, helper)
    finally:
        if stream is not None:  # closed by _finish, unless it did not get there
            with contextlib.suppress(OutputFolderError):  # the error that stopped it is raised
                stream.close()
        if helper is not None:
            helper.close()


def _finish(path, out, plots, scenario, result, master, engine, method, summary, signals,
            recorder, stream, quadrotor, waypoints, helper) -> dict:
    """The report of a finished run and, with ``out``, its files."""
    report = dict(summary.result) if summary is not None else dict(signals.result)
    if summary is not None and signals is not None:
        report["variables"] = signals.result["variables"]
    report["wall_time"] = result.wall_time
    report["real_time_factor"] = (result.stop_time - master.start_time) / result.wall_time \
        if result.wall_time > 0 else None
    report["scenario"] = str(path)
    report["description"] = scenario.description
    report["engine"] = engine
    report["method"] = method
    report["step_size"] = scenario.step_size
    if out is not None:
        files = ["results.csv", "summary.json"]
        title = _title(scenario, path)
        job = {}
        if plots and quadrotor:
            job = dict(_plot_job(scenario, path, waypoints, result.stop_time),
                       altitude=report.get("altitude"))
        sent = False
        if helper is not None and job:
            from .plots import columns_used

            sent = helper.submit("write_plots", recorder, out, columns=columns_used(), **job)
        stream.close()  # its last rows, while the helper draws
        if plots:
            from .plots import write_plots, write_signal_plots

            written = helper.result() if sent else None
            if written is None:
                written = write_plots(recorder, out, **job) if quadrotor else \
                    write_signal_plots(recorder, out, title=title)
            files += [p.name for p in written]
        report["files"] = files
        write_summary(report, out / "summary.json")
    return report


def _plot_job(scenario: Scenario, path, waypoints, stop_time: float) -> dict:
    """The arguments of :func:`.plots.write_plots` for a run that stopped at ``stop_time``,
    but the summary's altitude."""
    return dict(waypoints=waypoints, faults=fault_intervals(scenario.events, stop_time),
                gusts=gust_intervals(scenario.params.get("wind"), scenario.events, stop_time),
                title=_title(scenario, path))


def _title(scenario: Scenario, path) -> str:
    return scenario.description or Path(path).stem


def _waypoints(traj_params) -> list | None:
    if traj_params is None or not hasattr(traj_params, "n_waypoints"):
        return None
    from ..components.trajectory import waypoints

    return waypoints(traj_params)


def format_summary(s: dict) -> str:
    """One paragraph: status, fault and its detection, alarms, tracking, speed."""
    parts = [f"{Path(str(s.get('scenario', ''))).name}: {s['status']} at t = "
             f"{s['stop_time']:.3f} s"]
    if s.get("reason"):
        parts[-1] += f" ({s['reason']})"
    if s.get("error"):
        parts[-1] += f" ({s['error']})"

    def num(x, unit, spec=".3g"):
        return fmt(x, spec, unit, missing="n/a")

    if "tracking" not in s:  # not the quadrotor: the recorded outputs
        stats = s.get("variables") or {}
        shown = []
        for name, v in list(stats.items())[:_SHOWN]:
            if "min" in v:
                shown.append(f"{name} in [{v['min']:.4g}, {v['max']:.4g}], final "
                             f"{v['final']:.6g}")
            else:
                shown.append(f"{name} final {v['final']!r}, {v['changes']} changes")
        more = len(stats) - len(shown)
        parts.append(f"{len(stats)} output{'s' if len(stats) != 1 else ''} recorded"
                     + (": " + ", ".join(shown) if shown else "")
                     + (f" (and {more} more in summary.json)" if more > 0 else ""))
        rtf = s.get("real_time_factor")
        parts.append(f"{s.get('steps', 0)} steps in {num(s.get('wall_time'), 's')} "
                     f"({num(rtf, 'x real time', '.2f')})")
        return "; ".join(parts) + "."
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
    parts.append(f"tracking error RMS {num(tr.get('rms'), 'm')}, max {num(tr.get('max'), 'm')}, "
                 f"final {num(tr.get('final'), 'm')}"
                 + (f", max after fault {num(tr.get('max_after_fault'), 'm')}"
                    if tr.get("max_after_fault") is not None else ""))
    alt = s.get("altitude") or {}
    if alt.get("loss_after_fault") is not None:
        parts.append(f"altitude lost after the fault {num(alt['loss_after_fault'], 'm')} "
                     f"(lowest {num(alt.get('lowest_after_fault'), 'm')})")
    rtf = s.get("real_time_factor")
    parts.append(f"{s.get('steps', 0)} steps in {num(s.get('wall_time'), 's')} "
                 f"({num(rtf, 'x real time', '.2f')})")
    return "; ".join(parts) + "."


def check_scenarios(paths: Sequence[str | Path]) -> list[tuple[Path, Scenario | None, list]]:
    """``(path, scenario, problems)`` for each scenario file: problems are the SSD connectors
    that disagree with the components' variables, as :class:`InputFileError` (a run refuses
    the first of them; a bad file raises InputFileError)."""
    out = []
    for path in paths:
        scenario = load_scenario(path)
        out.append((Path(path), scenario, connector_problems(scenario)))
    return out


# --- command line -----------------------------------------------------------------------------
def create_command_parser(parser) -> None:
    """``quadfdi run SCENARIO ...``: the options map onto :func:`run_scenario`."""
    parser.add_argument("scenario", type=Path,
                        help="scenario file (.json, .yaml, .yml), or the name of a shipped one: "
                        + ", ".join(shipped(SCENARIO_DIR)))
    parser.add_argument("--engine", choices=ENGINES, default="cosim",
                        help="cosim (default): the FMUs through fmpy, built when missing or "
                        "stale; inprocess: the component objects in this process")
    parser.add_argument("--out", type=Path, default=None,
                        help="results folder (default: results/<scenario stem>)")
    parser.add_argument("--quiet", action="store_true", help="do not print the summary")
    parser.add_argument("--method", choices=(JACOBI, GAUSS_SEIDEL), default=JACOBI,
                        help="master algorithm (default: %(default)s)")
    parser.add_argument("--order", default=None, metavar="A,B,...",
                        help="gauss-seidel: the components in stepping order, comma-separated "
                        "(default: the SSD's order)")
    parser.add_argument("--output-interval", type=int, default=1, metavar="N",
                        help="record every N-th step in results.csv and the plots (default: 1)")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument("--fmu-dir", type=Path, default=None,
                        help="folder of the project's FMUs (default: build/fmus of the "
                        "checkout, or $QUADFDI_FMU_DIR)")
    parser.add_argument("--record", default=None, metavar="C.OUT,...",
                        help="the outputs to record, summarize and plot, as component.output, "
                        "comma-separated (default: the scenario's record, else every output)")
    parser.set_defaults(command=command)


def command(args) -> int:
    """0 completed, 1 failed, 3 crashed (a bad input raises: exit 2)."""
    args.scenario = resolve(args.scenario, SCENARIO_DIR)
    out = args.out if args.out is not None else Path("results") / args.scenario.stem
    if args.output_interval < 1:
        raise QuadfdiError(f"--output-interval = {args.output_interval} is not allowed: an "
                           "integer >= 1")
    summary = run_scenario(args.scenario, engine=args.engine, out=out, quiet=args.quiet,
                           method=args.method, output_interval=args.output_interval,
                           plots=not args.no_plots, fmu_dir=args.fmu_dir,
                           order=args.order.split(",") if args.order else None,
                           record=_names(args.record) if args.record is not None else None)
    if not args.quiet:
        print(format_summary(summary))
    return _STATUS_EXIT.get(summary["status"], EXIT_FAILED)


def _names(text: str) -> list[str]:
    """``a.x,b.y[2]`` -> ``["a.x", "b.y[2]"]`` (a comma inside brackets, as in ``L[3,7]``,
    stays)."""
    out, depth, cur = [], 0, ""
    for ch in text:
        depth += (ch == "[") - (ch == "]")
        if ch == "," and depth == 0:
            out.append(cur.strip())
            cur = ""
        else:
            cur += ch
    out.append(cur.strip())
    return [n for n in out if n] or [text]


def create_check_parser(parser) -> None:
    """``quadfdi check SCENARIO...``."""
    parser.add_argument("scenario", type=Path, nargs="+",
                        help="scenario files, or names of shipped ones")
    parser.set_defaults(command=check_command)


def check_command(args) -> int:
    """0 every file checks out, 2 a connector disagrees (a bad file raises: exit 2): the checks
    of ``quadfdi run`` before it builds or runs anything."""
    status = EXIT_OK
    paths = [resolve(p, SCENARIO_DIR) for p in args.scenario]
    for path, scenario, problems in check_scenarios(paths):
        for m in problems:
            print(str(m), file=sys.stderr)
            status = EXIT_INPUT
        if not problems:
            print(f"{path}: ok ({scenario.n_steps} steps of {scenario.step_size:g} s, "
                  f"{len(scenario.events)} events, system {scenario.system.file})")
            for name, table in scenario.tables.items():
                what = "foreign FMU, checked against" if name in scenario.fmus else \
                    "project component, checked against its class"
                print(f"  {name}: {what} {table.label}")
    return status
