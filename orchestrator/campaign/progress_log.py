"""The campaign's progress log, ``DIR/progress.jsonl``: one fsynced line per finished case."""
from __future__ import annotations

import json
import os
from pathlib import Path

__all__ = ["read_progress", "ProgressLog"]


def read_progress(path: str | Path) -> dict[str, dict]:
    """``{case id: record}`` of DIR/progress.jsonl (the last record of a case wins; a line cut
    short by an interrupted write is ignored)."""
    path = Path(path)
    out: dict[str, dict] = {}
    if not path.is_file():
        return out
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(rec, dict) and isinstance(rec.get("case"), str) and \
                isinstance(rec.get("row"), dict):
            out[rec["case"]] = rec
    return out


class ProgressLog:
    """DIR/progress.jsonl, appended and fsynced as each case finishes."""

    def __init__(self, path: Path):
        self.path = path
        # a line cut short by a kill would glue to the next record: start on a fresh line
        if path.is_file() and path.stat().st_size:
            with path.open("rb") as f:
                f.seek(-1, os.SEEK_END)
                if f.read(1) != b"\n":
                    with path.open("ab") as g:
                        g.write(b"\n")
        self._f = path.open("a", encoding="utf-8")

    def append(self, record: dict) -> None:
        self._f.write(json.dumps(record, allow_nan=False, separators=(",", ":")) + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())

    def close(self) -> None:
        self._f.close()
