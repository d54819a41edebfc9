"""Scenario campaigns: parameter sweeps and Monte Carlo runs of one base scenario.

    quadfdi sweep SPEC [--out DIR] [--workers N] [--scheduler tcp://HOST:PORT]
                       [--engine inprocess|cosim] [--quiet]

The spec (:mod:`.spec`) is expanded into cases (:mod:`.synthesis`). Each case is one
orchestrated run (:func:`..run.run_scenario`, in :func:`.worker.run_case`) of the scenario
written to ``DIR/cases/<id>.json`` (runnable on its own with ``quadfdi run``). Its results row
holds the case's factors and the summary fields of :data:`.worker.SUMMARY_COLUMNS`; the table
(:mod:`.table`) is written to ``DIR/results.csv`` and ``DIR/results.parquet``, sorted by case id,
and does not depend on the number of workers or their order (only ``wall_time`` changes from
run to run); the report (:mod:`.report`) adds plots and ``summary.txt``.

Nothing is lost: each finished case is appended (and fsynced) to ``DIR/progress.jsonl``
(:mod:`.progress_log`); a campaign started again on the same DIR skips the cases found there
whose scenario and engine are unchanged. A case that raises becomes a row with status ``failed``
and its error.

Execution (:mod:`.runners`): a local pool of ``workers`` processes (default one per core) started
with the "spawn" method (FMU modules loaded by pythonfmu must not be inherited by forked
workers), or with ``scheduler`` an existing Dask distributed cluster (one task per case, gathered
as completed; its workers need quadfdi installed, and the base's system at the same path unless
it is the project's own ``ssp/``).
"""
from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from ..errors import QuadfdiError
from ..observers.progress import ProgressBar, hms
from ..paths import SWEEP_DIR, resolve, shipped
from .progress_log import ProgressLog, read_progress
from .runners import MAX_ATTEMPTS, run_dask, run_local
from .spec import Spec, load_spec
from .worker import SUMMARY_COLUMNS, run_case
from .table import write_table

__all__ = ["CampaignResult", "CaseProgress", "run_campaign", "create_command_parser"]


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
    numbers of cases run now and taken from an earlier run, the report's files and text."""

    spec: Spec
    out: Path
    rows: list[dict]
    columns: list[str]
    ran: int
    skipped: int
    wall_time: float
    files: list[Path] = field(default_factory=list)
    summary: str = ""


def run_campaign(spec: str | Path | Spec, out: str | Path | None = None, *,
                 workers: int | None = None, scheduler: str | None = None,
                 engine: str = "inprocess", quiet: bool = False, report: bool = True,
                 case_hook: Callable[[dict], None] | None = None,
                 max_attempts: int = MAX_ATTEMPTS, progress_stream=None) -> CampaignResult:
    """Run (or resume) the campaign of ``spec`` into ``out`` (default results/<spec stem>).

    ``workers`` local processes (default one per core; 0: in this process), or the Dask cluster
    at ``scheduler``. ``case_hook`` is called in the worker with the task before each case
    (tests use it to make a worker die). Writes DIR/cases/, DIR/progress.jsonl,
    DIR/results.csv and .parquet, and with ``report`` the plots and DIR/summary.txt; prints the
    summary unless ``quiet``.
    """
    from ..run import ENGINES

    if engine not in ENGINES:
        raise QuadfdiError(f"engine {engine!r} is not allowed: one of {', '.join(ENGINES)}")
    if workers is not None and (not isinstance(workers, int) or workers < 0):
        raise QuadfdiError(f"workers = {workers!r} is not allowed: an integer >= 0")
    t_start = time.perf_counter()
    spec = spec if isinstance(spec, Spec) else load_spec(spec)
    out = Path(out) if out is not None else Path("results") / spec.file.stem
    cases_dir = out / "cases"
    cases_dir.mkdir(parents=True, exist_ok=True)
    for c in spec.cases:
        p = cases_dir / f"{c.id}.json"
        text = c.text
        if not p.is_file() or p.read_text(encoding="utf-8") != text:
            p.write_text(text, encoding="utf-8")
    (out / "campaign.json").write_text(json.dumps({
        "spec": str(spec.file.resolve()), "description": spec.description,
        "base": str(spec.base), "seed": spec.seed, "cases": len(spec.cases),
        "factors": list(spec.factor_names), "engine": engine}, indent=2) + "\n",
        encoding="utf-8")

    progress_path = out / "progress.jsonl"
    done: dict[str, dict] = {}
    for cid, rec in read_progress(progress_path).items():
        done[cid] = rec
    by_id = {c.id: c for c in spec.cases}
    finished = {cid: rec["row"] for cid, rec in done.items()
                if cid in by_id and rec.get("digest") == by_id[cid].digest
                and rec.get("engine") == engine}
    pending = [c for c in spec.cases if c.id not in finished]
    if engine == "cosim" and pending:
        _prebuild_fmus(spec)

    marker_dir = out / "running"
    marker_dir.mkdir(exist_ok=True)
    for stale in marker_dir.iterdir():
        stale.unlink()
    tasks = [{"case": c.id, "text": c.text, "path": str((cases_dir / f"{c.id}.json").resolve()),
              "engine": engine, "hook": case_hook,
              "marker_dir": None if scheduler else str(marker_dir.resolve())}
             for c in pending]

    log = ProgressLog(progress_path)
    bar = CaseProgress(len(spec.cases), len(finished), not quiet, progress_stream)

    def on_result(res: dict, attempts: int) -> None:
        cid = res["case"]
        row = res["row"]
        log.append({"case": cid, "digest": by_id[cid].digest, "engine": engine,
                    "attempts": attempts, "pid": res.get("pid"), "row": row})
        finished[cid] = row
        bar.update(row)

    try:
        if scheduler:
            run_dask(tasks, scheduler, on_result)
        elif workers == 0:
            for t in tasks:
                on_result(run_case(t), 1)
        else:
            run_local(tasks, workers or os.cpu_count() or 1, on_result, marker_dir,
                       max_attempts)
    finally:
        bar.close()
        log.close()
    try:
        marker_dir.rmdir()
    except OSError:
        pass

    columns = ["case", "block", "seed", *spec.factor_names, *SUMMARY_COLUMNS]
    rows = []
    for c in spec.cases:
        row = {"case": c.id, "block": c.block, "seed": c.seed}
        row.update({n: c.factors.get(n) for n in spec.factor_names})
        row.update({k: finished[c.id].get(k) for k in SUMMARY_COLUMNS})
        rows.append(row)
    write_table(rows, columns, out)
    result = CampaignResult(spec=spec, out=out, rows=rows, columns=columns, ran=len(pending),
                            skipped=len(spec.cases) - len(pending),
                            wall_time=time.perf_counter() - t_start)
    if report:
        from .report import write_report

        result.files, result.summary = write_report(rows, out, spec=spec, result=result)
        if not quiet:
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
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bar and no summary on the terminal")
    parser.set_defaults(command=command)


def command(args) -> int:
    """0 every case ran (crashes included), 1 a case failed, 130 interrupted."""
    if args.workers is not None and args.workers < 1:
        raise QuadfdiError(f"--workers = {args.workers} is not allowed: an integer >= 1")
    if args.scheduler is not None and "://" not in args.scheduler:
        raise QuadfdiError(f"--scheduler = {args.scheduler!r} is not allowed: an address like "
                           "tcp://HOST:PORT")
    args.spec = resolve(args.spec, SWEEP_DIR)
    try:
        result = run_campaign(args.spec, args.out, workers=args.workers,
                              scheduler=args.scheduler, engine=args.engine, quiet=args.quiet)
    except KeyboardInterrupt:
        print("quadfdi sweep: interrupted; the finished cases are kept in progress.jsonl: run "
              "the same command again to resume", file=sys.stderr)
        return 130
    return 1 if any(r["status"] == "failed" for r in result.rows) else 0
