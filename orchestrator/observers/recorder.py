"""The recorder: outputs kept every N steps in preallocated lists, and their CSV file."""
from __future__ import annotations

from pathlib import Path
from typing import Iterable, Sequence

from ..master import Observer, RunInfo, RunResult

__all__ = ["Recorder", "write_csv"]


class Recorder(Observer):
    """Outputs every ``output_interval`` steps (and at the last observed step).

    ``variables``: ``slave.output`` names to keep (default every output of every slave); a name
    that the run does not have raises ``KeyError`` at start.
    """

    def __init__(self, variables: Sequence[str] | None = None, output_interval: int = 1):
        if not isinstance(output_interval, int) or output_interval < 1:
            raise ValueError(f"output_interval = {output_interval!r} is not allowed: "
                             "an integer >= 1")
        self.variables = None if variables is None else list(variables)
        self.interval = output_interval
        self.names: list[str] = []
        self.types: list[str] = []
        self._n = 0
        self._ks: list[int] = []
        self._last_k = -1
        self._last: list | None = None

    def start(self, info: RunInfo) -> None:
        self.info = info
        rows = info.n_steps // self.interval + 2
        self._ks = [0] * rows
        self._n = 0
        if self.variables is None:
            self._sel = None
            self.names = info.qualified_names()
            self.types = [t for ts in info.output_types for t in ts]
            self._rows = [[None] * rows for _ in info.slave_names]
        else:
            sel = []
            for name in self.variables:
                where = info.locate(name)
                if where is None:
                    raise KeyError(f"recorder: no output {name!r} in this run")
                sel.append(where)
            self._sel = sel
            self.names = list(self.variables)
            self.types = [info.output_types[s][j] for s, j in sel]
            self._rows = [None] * rows

    def observe(self, k: int, t: float, outputs: Sequence[list]) -> None:
        self._last_k = k
        if k % self.interval:
            self._last = list(outputs)
            return None
        self._last = None
        self._store(k, outputs)
        return None

    def _store(self, k: int, outputs: Sequence[list]) -> None:
        r = self._n
        self._ks[r] = k
        if self._sel is None:
            for s, rows in enumerate(self._rows):
                rows[r] = outputs[s]
        else:
            self._rows[r] = [outputs[s][j] for s, j in self._sel]
        self._n = r + 1

    def finish(self, result: RunResult) -> None:
        if self._last is not None:  # the run ended between two recorded steps
            self._store(self._last_k, self._last)
            self._last = None

    def __len__(self) -> int:
        return self._n

    @property
    def times(self) -> list[float]:
        """Recorded times, s (start + k dt, rounded to 1e-9 s)."""
        t0, dt = self.info.start_time, self.info.step_size
        # k dt carries binary round-off (3.0220000000000002); 1e-9 s is far below any step
        return [round(t0 + k * dt, 9) for k in self._ks[:self._n]]

    def column(self, name: str) -> list | None:
        """The recorded values of ``slave.output``, or None if it was not recorded."""
        if name not in self.names:
            return None
        n = self._n
        if self._sel is None:
            s, j = self.info.locate(name)
            return [row[j] for row in self._rows[s][:n]]
        c = self.names.index(name)
        return [row[c] for row in self._rows[:n]]

    def rows(self) -> Iterable[list]:
        """Each recorded row: time, then the values in ``names`` order."""
        times = self.times
        if self._sel is None:
            for r in range(self._n):
                row = [times[r]]
                for rows in self._rows:
                    row.extend(rows[r])
                yield row
        else:
            for r in range(self._n):
                yield [times[r], *self._rows[r]]


def write_csv(recorder: Recorder, path: str | Path) -> Path:
    """Write the recording as CSV: a ``time`` column (s) then one column per ``slave.output``;
    reals with full precision, Integer and Enumeration outputs as integers, Booleans as 1 / 0,
    Strings quoted (RFC 4180: a quote inside doubled)."""
    path = Path(path)
    ints = [n + 1 for n, t in enumerate(recorder.types) if t in ("Integer", "Enumeration",
                                                                  "Boolean")]
    strings = [n + 1 for n, t in enumerate(recorder.types) if t == "String"]
    with path.open("w", encoding="utf-8", newline="") as f:
        f.write(",".join(["time", *(_quoted(n) if "," in n or '"' in n else n
                                    for n in recorder.names)]) + "\n")
        for row in recorder.rows():
            for c in ints:
                row[c] = int(row[c])
            if strings:
                text = [repr(v) for v in row]
                for c in strings:
                    text[c] = _quoted(row[c])
                f.write(",".join(text) + "\n")
            else:
                f.write(",".join(map(repr, row)) + "\n")
    return path


def _quoted(text: str) -> str:
    return '"' + str(text).replace('"', '""') + '"'

