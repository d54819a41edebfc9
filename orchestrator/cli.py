"""The ``quadfdi`` command: one subcommand per library function, each parser defined next to it.

    quadfdi run SCENARIO [--engine cosim|inprocess] [--out DIR] ...    (.run)
    quadfdi check SCENARIO ...                                           (.run)
    quadfdi cases [--engine ...] [--workers N]                           (.paper_cases)
    quadfdi sweep SPEC [--out DIR] [--workers N] [--scheduler ADDRESS]   (.campaign)
    quadfdi build [NAME ...] [--out DIR] [--force]                       (fmus.build)
    quadfdi validate FMU ...                                             (fmus.validate)
    quadfdi ssp [--out build/quadfdi.ssp] ...                            (.system.pack)
    quadfdi params [--write]                                             (.system.parameter_sets)
    quadfdi design                                                       (.design)

Each module's ``create_command_parser(parser)`` adds the options (named as the library's
keyword arguments) and sets ``command``, the function that runs it and returns the exit code.

Exit codes: 0 the run completed (also when an FMU asked to stop it early), or every file checked
out; 1 the run failed (a component raised an error) or an FMU build failed; 2 a bad command line, scenario, spec or system file (one line
on stderr naming the file, the field, the value and what is allowed), or an engine that is not
available, or an output folder that cannot be used (a filesystem error: read-only, full, not a
folder; held by another run; another spec's campaign); 3 the run ended early because the vehicle
was lost (tilt past 90 deg, below ground, non-finite state); 4 (``sweep``) the campaign is
incomplete: cases pending that the infrastructure did not finish (a lost Dask scheduler, a worker
that kept dying), the finished ones kept: the same command runs the rest; 130 interrupted.
"""
from __future__ import annotations

import argparse
import gc
import importlib
import sys
from typing import Sequence

from .errors import QuadfdiError

__all__ = ["main", "console", "build_parser", "COMMANDS"]

#: (name, help, "module:function" that adds the subcommand's options)
COMMANDS = (
    ("run", "run a scenario and write its results", ".run:create_command_parser"),
    ("check", "check scenario files and their systems without running",
     ".run:create_check_parser"),
    ("cases", "run the paper's cases and print one table", ".paper_cases:create_command_parser"),
    ("sweep", "run a campaign of scenarios: a sweep or Monte Carlo",
     ".campaign.campaign:create_command_parser"),
    ("build", "build the FMUs that are missing or stale (one per component)",
     "..fmus.build:create_command_parser"),
    ("validate", "validate FMUs against the FMI 2.0 standard",
     "..fmus.validate:create_validate_parser"),
    ("ssp", "pack the system and its FMUs into one .ssp archive",
     ".system.pack:create_command_parser"),
    ("params", "check (or write) ssp/*.ssv against the components' defaults",
     ".system.parameter_sets:create_command_parser"),
    ("design", "compute the detector's observer gain L and the controller's fault-mode gains "
     "with python-control",
     ".design:create_command_parser"),
)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser; with ``only`` a known subcommand, only that one's module is imported (its
    options are all that is parsed), which keeps a run's start-up short."""
    parser = argparse.ArgumentParser(prog="quadfdi", description="Quadrotor rotor-failure "
                                     "detection and fault-tolerant control: co-simulation runs.")
    sub = parser.add_subparsers(dest="subcommand", metavar="COMMAND")
    for name, help_text, where in COMMANDS:
        p = sub.add_parser(name, help=help_text, description=help_text[0].upper() + help_text[1:]
                           + ".")
        if only is None or name == only:
            module, func = where.split(":")
            getattr(importlib.import_module(module, __package__), func)(p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``quadfdi``; returns the exit code (see the module docstring)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    first = argv[0] if argv else None
    parser = build_parser(first if first in {c[0] for c in COMMANDS} else None)
    args = parser.parse_args(argv)
    if args.subcommand is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return args.command(args)
    except QuadfdiError as e:
        print(f"quadfdi {args.subcommand}: error: {e}", file=sys.stderr)
        return getattr(e, "exit_code", 2)


def console() -> int:
    """The ``quadfdi`` executable: :func:`main`, then every object the process holds is
    frozen out of the garbage collector (``gc.freeze``) before the interpreter exits.

    The interpreter's exit ends with a full collection over every object still alive, which
    then are freed anyway: 0.05-0.07 s after an in-process run, 0.08-0.14 s after a cosim one
    (six FMUs) on the project's machine, 0.02-0.03 s frozen. The files the commands write are
    closed by then; the exit handlers (``atexit``) run as before. Only for the executable: a
    process that goes on after :func:`main` (the tests) keeps its collector."""
    code = main()
    gc.freeze()
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(console())
