"""The ``quadfdi`` command.

    quadfdi run SCENARIO [--engine inprocess|cosim] [--out DIR] [--quiet]
                         [--method jacobi|gauss-seidel] [--order A,B,...]
                         [--output-interval N] [--no-plots]
    quadfdi check SCENARIO [SCENARIO ...]

Exit codes: 0 the run completed (or every file checked out); 1 the run failed (a component raised
an error); 2 a bad command line, scenario or system file (one line on stderr naming the file, the
field, the value and what is allowed), or an engine that is not available; 3 the run ended early
because the vehicle was lost (tilt past 90 deg, below ground, non-finite state).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

from .engine import ENGINES, run_scenario
from .errors import QuadfdiError
from .master import GAUSS_SEIDEL, JACOBI

__all__ = ["main", "EXIT_OK", "EXIT_FAILED", "EXIT_INPUT", "EXIT_CRASHED"]

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_INPUT = 2
EXIT_CRASHED = 3
_STATUS_EXIT = {"completed": EXIT_OK, "failed": EXIT_FAILED, "crashed": EXIT_CRASHED}


def _run_parser(sub) -> None:
    p = sub.add_parser("run", help="run a scenario and write its results",
                       description="Run SCENARIO (JSON or YAML) on its system and write "
                       "results.csv, summary.json and plots into --out.")
    p.add_argument("scenario", type=Path, help="scenario file (.json, .yaml, .yml)")
    p.add_argument("--engine", choices=ENGINES, default="cosim",
                   help="cosim (default): the FMUs of build/fmus through fmpy, built when "
                   "missing; inprocess: the component objects in this process")
    p.add_argument("--out", type=Path, default=None,
                   help="results folder (default: results/<scenario stem>)")
    p.add_argument("--quiet", action="store_true", help="do not print the summary")
    p.add_argument("--method", choices=(JACOBI, GAUSS_SEIDEL), default=JACOBI,
                   help="master algorithm (default: %(default)s)")
    p.add_argument("--order", default=None, metavar="A,B,...",
                   help="gauss-seidel: the components in stepping order, comma-separated "
                   "(default: the SSD's order)")
    p.add_argument("--output-interval", type=int, default=1, metavar="N",
                   help="record every N-th step in results.csv and the plots (default: 1)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    out = args.out if args.out is not None else Path("results") / args.scenario.stem
    if args.output_interval < 1:
        print(f"quadfdi run: error: --output-interval = {args.output_interval} is not allowed: "
              "an integer >= 1", file=sys.stderr)
        return EXIT_INPUT
    summary = run_scenario(args.scenario, engine=args.engine, out=out, quiet=args.quiet,
                           method=args.method, output_interval=args.output_interval,
                           plots=not args.no_plots,
                           order=args.order.split(",") if args.order else None)
    return _STATUS_EXIT.get(summary["status"], EXIT_FAILED)


def _check_parser(sub) -> None:
    p = sub.add_parser("check", help="check scenario files and their systems without running",
                       description="Load each SCENARIO and its system; report any problem, "
                       "including SSD connectors that disagree with the component classes.")
    p.add_argument("scenario", type=Path, nargs="+", help="scenario files")
    p.set_defaults(func=_check)


def _check(args: argparse.Namespace) -> int:
    from .scenario import load_scenario
    from .ssd import check_connectors

    status = EXIT_OK
    for path in args.scenario:
        scenario = load_scenario(path)
        problems = check_connectors(scenario.system, scenario.classes)
        for m in problems:
            print(f"{scenario.system.file}: {m}", file=sys.stderr)
            status = EXIT_INPUT
        if not problems:
            print(f"{path}: ok ({scenario.n_steps} steps of {scenario.step_size:g} s, "
                  f"{len(scenario.events)} events, system {scenario.system.file})")
    return status


def _cases_parser(sub) -> None:
    from .cases import build_parser as cases_options

    p = sub.add_parser("cases", help="run the paper's cases and print one table",
                       description="Run the paper's cases (§5) and print one table.")
    cases_options(p)
    p.set_defaults(func=_cases)


def _cases(args: argparse.Namespace) -> int:
    from .cases import format_table, run_cases

    results = run_cases(args.engine, args.workers)
    print(format_table(results))
    return 0 if all(r["status"] == "completed" for r in results.values()) else EXIT_FAILED


def _design_parser(sub) -> None:
    p = sub.add_parser("design", help="compute the detector's observer gain L with python-control",
                       description="Linearize at hover, place the observer poles, solve the "
                       "Lyapunov equation and write components/detector_gains.py.")
    p.set_defaults(func=_design)


def _design(args: argparse.Namespace) -> int:
    from ..components.design import write_gains_module

    print(write_gains_module())
    return 0


def _build_parser(sub) -> None:
    p = sub.add_parser("build", help="build the FMUs (one per component)",
                       description="Build one FMI 2.0 co-simulation FMU per component.")
    p.add_argument("names", nargs="*", metavar="NAME",
                   help="plant, controller, detector, trajectory, wind (default: all)")
    p.add_argument("--out", default=None, help="folder (default: build/fmus of the checkout)")
    p.set_defaults(func=_build)


def _build(args: argparse.Namespace) -> int:
    from ..fmus.build import BuildError, build_fmus
    from .cosim import BUILD_DIR

    try:
        paths = build_fmus(args.out or BUILD_DIR, args.names or None)
    except BuildError as e:
        print(f"quadfdi build: error: {e}", file=sys.stderr)
        return EXIT_FAILED
    for path in paths:
        print(f"{path}  {path.stat().st_size // 1024} KiB")
    return EXIT_OK


def _validate_parser(sub) -> None:
    p = sub.add_parser("validate", help="validate FMUs against the FMI 2.0 standard",
                       description="Check FMUs with fmpy's validate_fmu and the project's own "
                       "packaging checks.")
    p.add_argument("fmus", nargs="+", metavar="FMU")
    p.set_defaults(func=_validate)


def _validate(args: argparse.Namespace) -> int:
    from ..fmus.build import validate_fmus

    bad = 0
    for path, problems in validate_fmus(args.fmus).items():
        print(f"{path}: {'valid' if not problems else f'{len(problems)} problem(s)'}")
        for p in problems:
            print(f"  - {p}")
        bad += bool(problems)
    return EXIT_OK if bad == 0 else EXIT_INPUT


def _sweep_parser(sub) -> None:
    p = sub.add_parser("sweep", help="run a campaign of scenarios: a sweep or Monte Carlo",
                       description="Expand SPEC (JSON or YAML: a base scenario and the factors to "
                       "vary) into cases, run each on a local pool or a Dask cluster, and write "
                       "DIR/results.csv, results.parquet, plots and summary.txt. A campaign "
                       "started again on the same DIR resumes where it stopped.")
    p.add_argument("spec", type=Path, help="sweep spec (.json, .yaml, .yml; see ssp/sweeps/)")
    p.add_argument("--out", type=Path, default=None,
                   help="campaign folder (default: results/<spec stem>)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local worker processes (default: one per core; not used with --scheduler)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on the Dask distributed cluster at ADDRESS (tcp://HOST:PORT)")
    p.add_argument("--engine", choices=ENGINES, default="inprocess",
                   help="inprocess (default): the component objects; cosim: the FMUs")
    p.add_argument("--quiet", action="store_true",
                   help="no progress bar and no summary on the terminal")
    p.set_defaults(func=_sweep)


def _sweep(args: argparse.Namespace) -> int:
    from .campaign import run_campaign

    if args.workers is not None and args.workers < 1:
        print(f"quadfdi sweep: error: --workers = {args.workers} is not allowed: an integer >= 1",
              file=sys.stderr)
        return EXIT_INPUT
    if args.scheduler is not None and "://" not in args.scheduler:
        print(f"quadfdi sweep: error: --scheduler = {args.scheduler!r} is not allowed: an "
              "address like tcp://HOST:PORT", file=sys.stderr)
        return EXIT_INPUT
    try:
        result = run_campaign(args.spec, args.out, workers=args.workers,
                              scheduler=args.scheduler, engine=args.engine, quiet=args.quiet)
    except KeyboardInterrupt:
        print("quadfdi sweep: interrupted; the finished cases are kept in progress.jsonl: run "
              "the same command again to resume", file=sys.stderr)
        return 130
    return EXIT_FAILED if any(r["status"] == "failed" for r in result.rows) else EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="quadfdi", description="Quadrotor rotor-failure "
                                     "detection and fault-tolerant control: co-simulation runs.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    _run_parser(sub)
    _check_parser(sub)
    _cases_parser(sub)
    _design_parser(sub)
    _build_parser(sub)
    _validate_parser(sub)
    _sweep_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``quadfdi``; returns the exit code (see the module docstring)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        return EXIT_INPUT
    try:
        return args.func(args)
    except QuadfdiError as e:
        print(f"quadfdi {args.command}: error: {e}", file=sys.stderr)
        return EXIT_INPUT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
