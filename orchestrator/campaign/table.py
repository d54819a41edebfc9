"""The campaign's table: ``results.csv`` and ``results.parquet``, one row per case."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

__all__ = ["write_table", "read_table"]


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    return str(v)


def write_table(rows: Sequence[dict], columns: Sequence[str], out: Path) -> list[Path]:
    """DIR/results.csv (empty cell for none) and DIR/results.parquet (pyarrow)."""
    import csv

    out = Path(out)
    files = [out / "results.csv"]
    with files[0].open("w", encoding="utf-8", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(columns)
        for row in rows:
            w.writerow([_cell(row.get(c)) for c in columns])
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:  # pragma: no cover - a dependency
        return files
    arrays = {}
    for c in columns:
        values = [row.get(c) for row in rows]
        kinds = {type(v) for v in values if v is not None}
        if kinds <= {int} and kinds:
            arrays[c] = pa.array(values, type=pa.int64())
        elif kinds <= {int, float} and kinds:
            arrays[c] = pa.array([None if v is None else float(v) for v in values],
                                 type=pa.float64())
        else:
            arrays[c] = pa.array([None if v is None else str(v) for v in values],
                                 type=pa.string())
    pq.write_table(pa.table(arrays), out / "results.parquet")
    files.append(out / "results.parquet")
    return files


def read_table(path: str | Path) -> list[dict]:
    """The rows of a results.csv, values as int, float or str (None for an empty cell)."""
    import csv

    def conv(s: str):
        if s == "":
            return None
        try:
            return int(s)
        except ValueError:
            pass
        try:
            return float(s)
        except ValueError:
            return s

    with Path(path).open(encoding="utf-8", newline="") as f:
        return [{k: conv(v) for k, v in row.items()} for row in csv.DictReader(f)]
