"""Scenario campaigns: parameter sweeps and Monte Carlo runs of one base scenario.

    quadfdi sweep SPEC [--out DIR] [--workers N] [--scheduler tcp://HOST:PORT]
                       [--engine inprocess|cosim] [--max-cases N] [--restart] [--quiet]

The spec (:mod:`.spec`) is sized (more than ``max_cases`` cases, default
:data:`.spec.MAX_CASES`, is refused with its count) and its cases generated one at a time
(:mod:`.synthesis`). Each case is one orchestrated run (:func:`..run.run_scenario`, in
:func:`.worker.run_case`) of the scenario written to ``DIR/cases/<id>.json`` (runnable on its own
with ``quadfdi run``). Its results row holds the case's factors and the summary fields of
:data:`.worker.SUMMARY_COLUMNS`; the table (:mod:`.table`) is written to ``DIR/results.csv`` and
``DIR/results.parquet``, sorted by case id, and does not depend on the number of workers or
their order (only ``wall_time`` changes from run to run); the report (:mod:`.report`) adds plots
and ``summary.txt``.

Nothing is lost (:mod:`.folder`, :mod:`.progress_log`): a run holds DIR's lock (a second run
on DIR is refused, naming the holder), DIR records its spec's digest (another spec's folder is
refused unless ``restart``), and each finished case is appended (and fsynced) to
``DIR/progress.jsonl``. A finished case is the flight's own result: completed, crashed, or
failed (the case raised: a row with status ``failed`` and its error). A case the
infrastructure did not finish (the run was interrupted or its scheduler lost, its worker kept
dying, its Dask task was cancelled or killed) is not recorded: it is ``pending``, a row with
that status and why, and a campaign started again on the same DIR runs it, skipping the cases
found finished whose scenario and engine are unchanged. A filesystem error on DIR (read-only,
full, not a folder) ends the run with an :class:`..errors.OutputFolderError`, the finished cases
kept.

Execution (:mod:`.runners`): a local pool of ``workers`` processes (default one per core) started
with the "spawn" method (FMU modules loaded by pythonfmu must not be inherited by forked
workers), which end themselves when the campaign's process is gone; or with ``scheduler`` an
existing Dask distributed cluster (one task per case, gathered as completed; its workers need
quadfdi installed, and the base's system at the same path unless it is the project's own
``ssp/``).

Exit codes of ``quadfdi sweep``: 0 every case finished and none failed (crashes included); 1 a
case failed; 2 bad input or an unusable DIR (a filesystem error, held by another run, another
spec's); 4 the campaign is incomplete, cases pending (a lost scheduler, workers that kept
dying): run the same command again to finish it; 130 interrupted.
"""
from __future__ import annotations

import os
import sys
import time
from contextlib import suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from ..errors import InputFileError, OutputFolderError, QuadfdiError
from ..observers.progress import ProgressBar, hms
from ..paths import SWEEP_DIR, resolve, shipped
from .folder import PROGRESS_FILE, CampaignFolder, folder_errors, os_error_text
from .progress_log import ProgressLog, read_progress
from .runners import MAX_ATTEMPTS, run_dask, run_local
from .spec import MAX_CASES, Spec, load_spec
from .worker import SUMMARY_COLUMNS, run_case
from .table import write_table

__all__ = ["CampaignResult", "CaseProgress", "run_campaign", "create_command_parser",
           "EXIT_PENDING"]

#: ``quadfdi sweep``'s exit code when cases are pending (the infrastructure did not finish them)
EXIT_PENDING = 4


class CaseProgress:
    """The campaign's progress bar: cases done of all, failures, time left (on a terminal)."""

    def __init__(self, total: int, done: int, enabled: bool, stream=None, force: bool = False):
        self.bar = ProgressBar(stream, enabled, force=force)
        self.total, self.done, self.start_done = total, done, done
        self.bad = 0
        self._draw()

    def update(self, row: dict) -> None:
        self.done += 1
        self.bad += row.get("status") == "failed"
        self._draw()

    def _draw(self) -> None:
        elapsed = self.bar.elapsed()
        ran = self.done - self.start_done
        left = elapsed / ran * (self.total - self.done) if ran else None
        eta = f", ~{hms(left)} left" if left is not None and self.done < self.total else ""
        bad = f", {self.bad} failed" if self.bad else ""
        self.bar.draw(self.done / self.total if self.total else 1.0,
                      f"{self.done}/{self.total} cases{bad}, {hms(elapsed)}{eta}")

    def close(self) -> None:
        self.bar.close()


@dataclass
class CampaignResult:
    """What :func:`run_campaign` did: the table's rows (sorted by case id), the folder, the
    numbers of cases finished now, taken from an earlier run, and pending (not finished by the
    infrastructure: their rows have status ``pending``; ``stopped`` says why the run ended
    early, if it did), the report's files and text."""

    spec: Spec
    out: Path
    rows: list[dict]
    columns: list[str]
    ran: int
    skipped: int
    wall_time: float
    pending: int = 0
    stopped: str | None = None
    files: list[Path] = field(default_factory=list)
    summary: str = ""


def run_campaign(spec: str | Path | Spec, out: str | Path | None = None, *,
                 workers: int | None = None, scheduler: str | None = None,
                 engine: str = "inprocess", quiet: bool = False, report: bool = True,
                 case_hook: Callable[[dict], None] | None = None,
                 max_attempts: int = MAX_ATTEMPTS, progress_stream=None,
                 max_cases: int = MAX_CASES, restart: bool = False) -> CampaignResult:
    """Run (or resume) the campaign of ``spec`` into ``out`` (default results/<spec stem>).

    ``workers`` local processes (default one per core; 0: in this process), or the Dask cluster
    at ``scheduler``. ``case_hook`` is called in the worker with the task before each case
    (tests use it to make a worker die). A spec of more than ``max_cases`` cases is refused;
    ``restart`` clears a folder (of this spec or another) and starts over. Writes DIR/cases/,
    DIR/progress.jsonl, DIR/results.csv and .parquet, and with ``report`` the plots and
    DIR/summary.txt; prints the summary unless ``quiet``. Raises
    :class:`..errors.OutputFolderError` for a folder that cannot be used or written (the
    finished cases kept).
    """
    from ..run import ENGINES

    if engine not in ENGINES:
        raise QuadfdiError(f"engine {engine!r} is not allowed: one of {', '.join(ENGINES)}")
    if workers is not None and (not isinstance(workers, int) or workers < 0):
        raise QuadfdiError(f"workers = {workers!r} is not allowed: an integer >= 0")
    if not isinstance(max_cases, int) or max_cases < 1:
        raise QuadfdiError(f"max_cases = {max_cases!r} is not allowed: an integer >= 1")
    t_start = time.perf_counter()
    spec = spec if isinstance(spec, Spec) else load_spec(spec, max_cases=max_cases)
    if len(spec.cases) > max_cases:
        raise InputFileError(spec.file, "(cases)", len(spec.cases), f"at most {max_cases} "
                             "cases; allow more with --max-cases N (max_cases)")
    out = Path(out) if out is not None else Path("results") / spec.file.stem
    info = {"spec": str(spec.file.resolve()), "description": spec.description,
            "base": str(spec.base), "seed": spec.seed, "cases": len(spec.cases),
            "factors": list(spec.factor_names), "engine": engine}
    with CampaignFolder(out, spec.digest, info, restart=restart):
        return _run(spec, out, workers=workers, scheduler=scheduler, engine=engine,
                    quiet=quiet, report=report, case_hook=case_hook,
                    max_attempts=max_attempts, progress_stream=progress_stream,
                    t_start=t_start)


def _run(spec: Spec, out: Path, *, workers, scheduler, engine, quiet, report, case_hook,
         max_attempts, progress_stream, t_start) -> CampaignResult:
    """The campaign in its locked folder."""
    cases_dir = out / "cases"
    progress_path = out / PROGRESS_FILE
    marker_dir = out / "running"
    finished: dict[str, dict] = {}
    pending: dict[str, tuple[int, str]] = {}  # case id -> its index, its scenario's digest
    with folder_errors(out, "cannot write the case files"):
        cases_dir.mkdir(exist_ok=True)
        done = read_progress(progress_path)
        for c in spec.cases:  # generated (and checked) one at a time, before any case runs
            p = cases_dir / f"{c.id}.json"
            text = c.text
            if not p.is_file() or p.read_text(encoding="utf-8") != text:
                p.write_text(text, encoding="utf-8")
            rec = done.pop(c.id, None)
            if rec is not None and rec.get("digest") == c.digest and \
                    rec.get("engine") == engine:
                finished[c.id] = rec["row"]
            else:
                pending[c.id] = (c.index, c.digest)
        del done
    if engine == "cosim" and pending:
        _prebuild_fmus(spec)
    with folder_errors(out, "cannot prepare the running-case markers"):
        marker_dir.mkdir(exist_ok=True)
        for stale in marker_dir.iterdir():  # the lock is ours: no other run's markers
            stale.unlink()
        log = ProgressLog(progress_path)

    def tasks():
        for index, _ in pending.values():
            c = spec.cases[index]
            yield {"case": c.id, "text": c.text,
                   "path": str((cases_dir / f"{c.id}.json").resolve()), "engine": engine,
                   "hook": case_hook, "marker_dir": None if scheduler else
                   str(marker_dir.resolve())}

    bar = CaseProgress(len(spec.cases), len(finished), not quiet, progress_stream)
    n_before = len(finished)

    def on_result(res: dict, attempts: int) -> None:
        cid = res["case"]
        row = res["row"]
        log.append({"case": cid, "digest": pending[cid][1], "engine": engine,
                    "attempts": attempts, "pid": res.get("pid"), "row": row})
        finished[cid] = row
        bar.update(row)

    try:
        if scheduler:
            outcome = run_dask(tasks(), scheduler, on_result)
        elif workers == 0:
            for t in tasks():
                on_result(run_case(t), 1)
            outcome = None
        else:
            outcome = run_local(tasks(), workers or os.cpu_count() or 1, on_result, marker_dir,
                                max_attempts)
    except OSError as e:
        kept = len(finished)
        raise OutputFolderError(out, f"the campaign stopped on a filesystem error: "
                                f"{os_error_text(e)}; {kept} of {len(spec.cases)} cases are "
                                f"finished and kept in {PROGRESS_FILE}: fix the folder (free "
                                "space, write access) and run the same command again",
                                e.errno) from None
    finally:
        bar.close()
        with suppress(OSError):
            log.close()
    with suppress(OSError):
        marker_dir.rmdir()

    unfinished = outcome.unfinished if outcome else {}
    stopped = outcome.stopped if outcome else None
    not_run = f"not run: {stopped}" if stopped else "not run"
    columns = ["case", "block", "seed", *spec.factor_names, *SUMMARY_COLUMNS]
    rows = []
    for c in spec.cases:
        row = {"case": c.id, "block": c.block, "seed": c.seed}
        row.update({n: c.factors.get(n) for n in spec.factor_names})
        got = finished.get(c.id)
        if got is None:
            got = {"status": "pending", "error": unfinished.get(c.id, not_run)}
        row.update({k: got.get(k) for k in SUMMARY_COLUMNS})
        rows.append(row)
    n_pending = len(spec.cases) - len(finished)
    result = CampaignResult(spec=spec, out=out, rows=rows, columns=columns,
                            ran=len(finished) - n_before, skipped=n_before,
                            wall_time=time.perf_counter() - t_start, pending=n_pending,
                            stopped=stopped)
    with folder_errors(out, f"cannot write the table and the report (the {len(finished)} "
                            f"finished cases are kept in {PROGRESS_FILE})"):
        write_table(rows, columns, out)
        if report:
            from .report import write_report

            result.files, result.summary = write_report(rows, out, spec=spec, result=result)
    if report and not quiet:
        print(result.summary)
    return result


def _prebuild_fmus(spec: Spec) -> None:
    """Build the project's FMUs once here rather than in every worker at the same time."""
    from ..run import prepare_fmus
    from ..scenario import load_scenario

    prepare_fmus(load_scenario(spec.base))




# --- command line -----------------------------------------------------------------------------
def create_command_parser(parser) -> None:
    """``quadfdi sweep SPEC ...``: the options map onto :func:`run_campaign`."""
    parser.add_argument("spec", type=Path, help="sweep spec (.json, .yaml, .yml), or the name of "
                        "a shipped one: " + ", ".join(shipped(SWEEP_DIR)))
    parser.add_argument("--out", type=Path, default=None,
                        help="campaign folder (default: results/<spec stem>)")
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help="local worker processes (default: one per core; not used with "
                        "--scheduler)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run on the Dask distributed cluster at ADDRESS (tcp://HOST:PORT)")
    parser.add_argument("--engine", choices=("inprocess", "cosim"), default="inprocess",
                        help="inprocess (default): the component objects; cosim: the FMUs")
    parser.add_argument("--max-cases", type=int, default=MAX_CASES, metavar="N",
                        help=f"refuse a spec of more than N cases (default {MAX_CASES})")
    parser.add_argument("--restart", action="store_true",
                        help="start over: remove the folder's cases, progress, table and report "
                        "first (also those of another spec)")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bar and no summary on the terminal")
    parser.set_defaults(command=command)


def command(args) -> int:
    """0 every case finished (crashes included), 1 a case failed, 2 bad input or an unusable
    folder, 4 cases pending (run the same command again), 130 interrupted."""
    if args.workers is not None and args.workers < 1:
        raise QuadfdiError(f"--workers = {args.workers} is not allowed: an integer >= 1")
    if args.max_cases < 1:
        raise QuadfdiError(f"--max-cases = {args.max_cases} is not allowed: an integer >= 1")
    if args.scheduler is not None and "://" not in args.scheduler:
        raise QuadfdiError(f"--scheduler = {args.scheduler!r} is not allowed: an address like "
                           "tcp://HOST:PORT")
    args.spec = resolve(args.spec, SWEEP_DIR)
    try:
        result = run_campaign(args.spec, args.out, workers=args.workers,
                              scheduler=args.scheduler, engine=args.engine, quiet=args.quiet,
                              max_cases=args.max_cases, restart=args.restart)
    except KeyboardInterrupt:
        print("quadfdi sweep: interrupted; the finished cases are kept in progress.jsonl: run "
              "the same command again to resume", file=sys.stderr)
        return 130
    if result.pending:
        first = next(r for r in result.rows if r["status"] == "pending")
        why = result.stopped or f"{first['case']}: {first['error']}"
        print(f"quadfdi sweep: incomplete: {why}; {len(result.rows) - result.pending} of "
              f"{len(result.rows)} cases are finished and kept in "
              f"{result.out / PROGRESS_FILE}, {result.pending} pending: run the same command "
              f"again{' (--scheduler: a running one)' if args.scheduler else ''} to run them",
              file=sys.stderr)
        return EXIT_PENDING
    return 1 if any(r["status"] == "failed" for r in result.rows) else 0
