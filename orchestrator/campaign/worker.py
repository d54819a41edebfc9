"""One case of a campaign, run in a worker process: its scenario, its summary as a table row.

:func:`run_case` never raises for the case's own failure: a crash, an FMU error or a bad case
becomes a row with its status (:data:`SUMMARY_COLUMNS`). What it raises is the infrastructure's
(the marker or a temporary file that cannot be written): the case is then not finished.

A local pool's worker runs :func:`watch_parent` first: it ends the worker when the campaign's
process is gone (even SIGKILLed), so that no worker runs on, or waits for work, forever.
"""
from __future__ import annotations

import contextlib
import os
import tempfile
import threading
import time
from pathlib import Path

__all__ = ["SUMMARY_COLUMNS", "TIMING_COLUMNS", "summary_row", "failed_row", "run_case",
           "watch_parent", "ORPHAN_EXIT"]

#: the exit status of a worker that ended because its campaign's process was gone
ORPHAN_EXIT = 75

#: summary fields of a row, after the case's id, block, seed and factors
SUMMARY_COLUMNS = ("status", "error", "detected", "detection_delay", "detection_rotor",
                   "isolation_correct", "n_alarms", "false_alarm_time", "alarm_time_after_fault",
                   "tracking_rms", "tracking_max", "tracking_max_after_fault", "tracking_final",
                   "altitude_lowest_after_fault", "altitude_loss_after_fault", "spin_rate", "stop_time", "wall_time")
#: the columns that change from run to run (everything else is determined by the spec)
TIMING_COLUMNS = ("wall_time",)


def summary_row(summary: dict) -> dict:
    """The summary fields of a results row from :func:`.engine.run_scenario`'s summary."""
    status = summary.get("status", "failed")
    fault = summary.get("fault")
    onset = fault["onset"] if fault else None
    stop = summary.get("stop_time")
    alarms = summary.get("alarms") or []
    det = summary.get("detection")
    tr = summary.get("tracking") or {}
    alt = summary.get("altitude") or {}

    def overlap(lo, hi):
        total = 0.0
        for a, b in alarms:
            b = stop if b is None else b
            total += max(0.0, min(b, hi) - max(a, lo))
        return round(total, 9)

    row = {
        "status": status,
        "error": summary.get("error") or summary.get("reason"),
        "detected": (int(det is not None) if fault else None),
        "detection_delay": det["delay"] if det else None,
        "detection_rotor": det["rotor"] if det else None,
        "isolation_correct": int(det["rotor"] == fault["rotor"]) if det and fault else None,
        "n_alarms": len(alarms) if stop is not None else None,
        "false_alarm_time": (overlap(0.0, onset if onset is not None else stop)
                             if stop is not None else None),
        "alarm_time_after_fault": overlap(onset, stop) if onset is not None and stop is not None
        else None,
        "tracking_rms": tr.get("rms"),
        "tracking_max": tr.get("max"),
        "tracking_max_after_fault": tr.get("max_after_fault"),
        "tracking_final": tr.get("final"),
        "altitude_lowest_after_fault": alt.get("lowest_after_fault"),
        "altitude_loss_after_fault": alt.get("loss_after_fault"),
        "spin_rate": (summary.get("spin_rate") or {}).get("mean_last_2s"),
        "stop_time": stop,
        "wall_time": None,
    }
    return row


def failed_row(error: str) -> dict:
    row = {c: None for c in SUMMARY_COLUMNS}
    row["status"] = "failed"
    row["error"] = " ".join(str(error).split())
    return row


def run_case(task: dict) -> dict:
    """Run one case (in a worker): ``task`` has ``case``, ``text`` (the scenario JSON),
    ``path`` (its file in DIR/cases, used when it holds the same text), ``engine``, ``hook``
    (a callable run first, for tests) and ``marker_dir`` (a file ``<case>`` there marks the
    case as running). Returns ``{"case", "row", "pid"}``; never raises for a case's error (an
    OSError writing the marker or the temporary case file is raised: the case did not run)."""
    marker = None
    if task.get("marker_dir"):
        marker = Path(task["marker_dir"]) / task["case"]
        marker.write_text(f"{os.getpid()}\n", encoding="utf-8")
    t0 = time.perf_counter()
    path = Path(task["path"]) if task.get("path") else None
    with contextlib.ExitStack() as stack:
        if path is None or not path.is_file() or path.read_text(encoding="utf-8") != task["text"]:
            # e.g. a remote Dask worker: the case as a file of its own
            path = Path(stack.enter_context(tempfile.TemporaryDirectory())) / \
                f"{task['case']}.json"
            path.write_text(task["text"], encoding="utf-8")
        try:
            hook = task.get("hook")
            if hook is not None:
                hook(task)
            from ..run import run_scenario

            row = summary_row(run_scenario(path, engine=task["engine"], quiet=True, plots=False))
        except Exception as e:  # a case's failure is a row, never the campaign's end
            row = failed_row(f"{type(e).__name__}: {e}")
    row["wall_time"] = round(time.perf_counter() - t0, 6)
    if marker is not None:
        try:
            marker.unlink()
        except OSError:
            pass
    return {"case": task["case"], "row": row, "pid": os.getpid()}


def watch_parent(parent_pid: int, interval: float = 0.25) -> None:
    """End this process (exit status :data:`ORPHAN_EXIT`) as soon as its parent is no longer
    ``parent_pid``: a daemon thread polls :func:`os.getppid`, which changes when the parent
    dies (the orphan is adopted by init or a subreaper). A local pool's initializer; a polled
    thread rather than Linux's PR_SET_PDEATHSIG, which fires when the parent's *thread* that
    started the worker ends, and the pool starts workers from more than one thread."""
    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(interval)
        os._exit(ORPHAN_EXIT)

    threading.Thread(target=watch, name="quadfdi-watch-parent", daemon=True).start()
