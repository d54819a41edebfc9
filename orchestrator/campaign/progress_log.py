"""The campaign's progress log, ``DIR/progress.jsonl``: one fsynced line per finished case.

Only a finished case has a record: its own result, a row of status ``completed``, ``crashed``
or ``failed`` (the case raised). A case the infrastructure did not finish (the pool's worker
kept dying, a Dask task was cancelled or its workers were killed, the scheduler was lost, the
run was interrupted) has none, so the next run of the campaign runs it.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

__all__ = ["read_progress", "ProgressLog"]

#: how the rows of cases that the infrastructure did not finish began before those cases were
#: left out of the log: such a record is not a finished case (the case runs again)
_NOT_FINISHED = ("dask: ", "the worker process died running this case",
                 "the worker pool kept breaking")


def read_progress(path: str | Path) -> dict[str, dict]:
    """``{case id: record}`` of the finished cases in DIR/progress.jsonl (the last record of a
    case wins; a line cut short by an interrupted write is ignored, and so is a ``failed`` row
    that an earlier version wrote for a case its infrastructure did not finish)."""
    path = Path(path)
    out: dict[str, dict] = {}
    if not path.is_file():
        return out
    with path.open(encoding="utf-8", errors="replace") as f:
        for line in f:
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(rec, dict) and isinstance(rec.get("case"), str) and \
                    isinstance(rec.get("row"), dict):
                out[rec["case"]] = rec
    for cid in [cid for cid, rec in out.items() if _not_finished(rec["row"])]:
        del out[cid]
    return out


def _not_finished(row: dict) -> bool:
    return row.get("status") == "failed" and str(row.get("error") or "").startswith(_NOT_FINISHED)


class ProgressLog:
    """DIR/progress.jsonl, appended and fsynced as each case finishes (unbuffered: a write that
    fails, e.g. on a full disk, raises its OSError at once and leaves at most one line cut
    short, which :func:`read_progress` ignores)."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_CLOEXEC,
                           0o644)
        try:
            # a line cut short by a kill would glue to the next record: start on a fresh line
            if os.fstat(self._fd).st_size:
                with self.path.open("rb") as f:
                    f.seek(-1, os.SEEK_END)
                    if f.read(1) != b"\n":
                        self._write(b"\n")
        except BaseException:
            os.close(self._fd)
            raise

    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            view = view[os.write(self._fd, view):]

    def append(self, record: dict) -> None:
        self._write((json.dumps(record, allow_nan=False, separators=(",", ":")) + "\n")
                    .encode())
        os.fsync(self._fd)

    def close(self) -> None:
        if self._fd >= 0:
            fd, self._fd = self._fd, -1
            os.close(fd)
