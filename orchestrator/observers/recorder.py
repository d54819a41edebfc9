"""The recorder: outputs kept every N steps in preallocated arrays, and their CSV file."""
from __future__ import annotations

from pathlib import Path
from typing import Iterable, Iterator, Sequence

from ..master import Observer, RunInfo, RunResult

__all__ = ["Recorder", "write_csv"]


class Recorder(Observer):
    """Outputs every ``output_interval`` steps (and at the last observed step).

    ``variables``: ``slave.output`` names to keep (default every output of every slave); a name
    that the run does not have raises ``KeyError`` at start.

    Storage is preallocated at ``start`` for the whole run: per slave (or for the selection) one
    float64 array of rows x outputs, which holds Real, Integer, Enumeration and Boolean values
    exactly (FMI integers are 32 bit); a block with a String output keeps its values as objects.
    A step copies the values in (no list is kept, so the garbage collector has nothing to walk).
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
        self._ks = None
        self._last_k = -1
        self._last: list | None = None

    def start(self, info: RunInfo) -> None:
        import numpy as np

        self.info = info
        rows = info.n_steps // self.interval + 2
        self._ks = np.zeros(rows, dtype=np.int64)
        self._n = 0
        if self.variables is None:
            self._sel = None
            self.names = info.qualified_names()
            self.types = [t for ts in info.output_types for t in ts]
            kinds = info.output_types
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
            kinds = [self.types]
        # one block per slave (every output) or one for the selection; name -> (block, column)
        self._blocks = []
        self._where: dict[str, tuple[int, int]] = {}
        col = 0
        for b, ts in enumerate(kinds):
            dtype = object if "String" in ts else np.float64
            self._blocks.append(np.zeros((rows, len(ts)), dtype=dtype))
            for j in range(len(ts)):
                self._where[self.names[col + j]] = (b, j)
            col += len(ts)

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
        try:
            if self._sel is None:
                for block, out in zip(self._blocks, outputs):
                    block[r] = out
            else:
                self._blocks[0][r] = [outputs[s][j] for s, j in self._sel]
        except (TypeError, ValueError):
            raise TypeError(self._not_a_number(k, outputs)) from None
        self._n = r + 1

    def _not_a_number(self, k: int, outputs: Sequence[list]) -> str:
        """What a row that numpy refused holds: the first value that is no number."""
        where = [(s, j) for s in range(len(outputs)) for j in range(len(outputs[s]))] \
            if self._sel is None else self._sel
        for s, j in where:
            value, kind = outputs[s][j], self.info.output_types[s][j]
            if kind != "String" and not isinstance(value, (int, float)):
                return (f"recorder: output {self.info.slave_names[s]}."
                        f"{self.info.output_names[s][j]} = {value!r} at step {k} is not "
                        f"allowed: a number (an FMI {kind})")
        return f"recorder: the outputs at step {k} cannot be stored"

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
        return [round(t0 + k * dt, 9) for k in self._ks[:self._n].tolist()]

    def array(self, name: str):
        """The recorded values of ``slave.output`` as a numpy array (a view: do not change it;
        float64, or object for a block with a String), or None if it was not recorded."""
        where = self._where.get(name)
        if where is None:
            return None
        b, j = where
        return self._blocks[b][:self._n, j]

    def column(self, name: str) -> list | None:
        """The recorded values of ``slave.output`` as a list of its type (float, int, bool,
        str), or None if it was not recorded."""
        a = self.array(name)
        if a is None:
            return None
        return _typed(a, self.types[self.names.index(name)])

    def columns(self) -> Iterator:
        """Each recorded column as a numpy array (see :meth:`array`), in ``names`` order."""
        n = self._n
        for block in self._blocks:
            for j in range(block.shape[1]):
                yield block[:n, j]

    def rows(self) -> Iterable[list]:
        """Each recorded row: time, then the values in ``names`` order (as :meth:`column`)."""
        cols = [_typed(c, kind) for c, kind in zip(self.columns(), self.types)]
        for r, t in enumerate(self.times):
            yield [t, *(c[r] for c in cols)]


def _typed(a, kind: str) -> list:
    """A stored column as a list of values of the FMI type ``kind``."""
    if kind in ("Integer", "Enumeration"):
        return [int(v) for v in a] if a.dtype == object else a.astype("int64").tolist()
    if kind == "Boolean":
        return [bool(v) for v in a] if a.dtype == object else (a != 0).tolist()
    if kind == "String":
        return [str(v) for v in a]
    return a.tolist() if a.dtype != object else [float(v) for v in a]


def write_csv(recorder: Recorder, path: str | Path) -> Path:
    """Write the recording as CSV: a ``time`` column (s) then one column per ``slave.output``;
    reals as the shortest text that reads back as the same double (``0``, ``0.05``, ``1e-07``,
    ``-0``, ``nan``), Integer and Enumeration outputs as integers, Booleans as 1 / 0, Strings
    quoted (RFC 4180: a quote inside doubled).

    The values are formatted by pyarrow's CSV writer, column by column outside the interpreter
    lock: four times as fast as Python's ``repr`` per value, and every value round-trips bit for
    bit (``float(text)`` is the recorded double)."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    path = Path(path)
    n = len(recorder)
    columns = [pa.array(recorder.times, type=pa.float64())]
    columns += [_arrow_column(values, kind)
                for values, kind in zip(recorder.columns(), recorder.types)]
    names = [f"c{i}" for i in range(len(columns))]
    header = ",".join(["time", *(_quoted(name) if "," in name or '"' in name else name
                                 for name in recorder.names)]) + "\n"
    with path.open("wb") as f:
        f.write(header.encode("utf-8"))
        if n:
            pacsv.write_csv(pa.Table.from_arrays(columns, names=names), f,
                            pacsv.WriteOptions(include_header=False, quoting_style="needed"))
    return path


def _arrow_column(values, kind: str):
    """A stored column (:meth:`Recorder.columns`) as a pyarrow array: reals as float64,
    Integer, Enumeration and Boolean as int64 (1 / 0), String as text."""
    import pyarrow as pa

    if kind == "String":
        return pa.array([str(v) for v in values], type=pa.string())
    if values.dtype == object:  # a block with a String output
        if kind == "Real":
            return pa.array([float(v) for v in values], type=pa.float64())
        return pa.array([int(v) for v in values], type=pa.int64())
    if kind == "Real":
        return pa.array(values, type=pa.float64())
    return pa.array(values.astype("int64"), type=pa.int64())


def _quoted(text: str) -> str:
    return '"' + str(text).replace('"', '""') + '"'

