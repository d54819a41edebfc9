"""The recorder: outputs kept every N steps in preallocated arrays, and their CSV file (written
after the run, or while it steps by :class:`CsvStream`)."""
from __future__ import annotations

from pathlib import Path
from typing import Iterable, Iterator, Sequence

from ..errors import folder_errors
from ..master import Observer, RunInfo, RunResult

__all__ = ["Recorder", "CsvStream", "write_csv", "csv_header", "arrow_rows", "write_table",
           "step_times", "CHUNK_ROWS", "TAIL_ROWS"]


class Recorder(Observer):
    """Outputs every ``output_interval`` steps (and at the last observed step).

    ``variables``: ``slave.output`` names to keep (default every output of every slave); a name
    that the run does not have raises ``KeyError`` at start.

    Storage is preallocated at ``start`` for the whole run: per slave (or for the selection) one
    float64 array of rows x outputs, which holds Real, Integer, Enumeration and Boolean values
    exactly (FMI integers are 32 bit); a block with a String output keeps its values as objects.
    A step copies the values in (no list is kept, so the garbage collector has nothing to walk).

    ``allocate``: where the numeric storage lives, a function of a byte count that returns a
    zeroed writable buffer of that size, or None for the process' own memory (the default).
    The step numbers (int64) and every float64 block are laid out in it one after the other,
    as :attr:`layout` describes: :class:`.plot_process.PlotProcess` gives a memory it shares
    with its helper, which reads the recording there instead of being sent it.
    """

    def __init__(self, variables: Sequence[str] | None = None, output_interval: int = 1,
                 allocate=None):
        if not isinstance(output_interval, int) or output_interval < 1:
            raise ValueError(f"output_interval = {output_interval!r} is not allowed: "
                             "an integer >= 1")
        self.variables = None if variables is None else list(variables)
        self.interval = output_interval
        self.allocate = allocate
        #: the buffer ``allocate`` returned at the last start (None: the process' own memory)
        self.buffer = None
        #: where the numeric storage lies in :attr:`buffer`: ``{"ks": offset, "rows": rows,
        #: "blocks": [(offset, columns) or None for an object block, ...]}`` (bytes)
        self.layout: dict | None = None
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
        numeric = [len(ts) for ts in kinds if "String" not in ts]
        size = 8 * rows * (1 + sum(numeric))
        buffer = self.allocate(size) if self.allocate is not None else None
        self.buffer = buffer
        if buffer is None:
            buffer = np.zeros(size, dtype=np.uint8)
        self._ks = np.ndarray((rows,), dtype=np.int64, buffer=buffer)
        offset = 8 * rows
        self.layout = {"ks": 0, "rows": rows, "blocks": []}
        self._blocks = []
        self._where: dict[str, tuple[int, int]] = {}
        col = 0
        for b, ts in enumerate(kinds):
            if "String" in ts:
                self._blocks.append(np.zeros((rows, len(ts)), dtype=object))
                self.layout["blocks"].append(None)
            else:
                self._blocks.append(np.ndarray((rows, len(ts)), dtype=np.float64,
                                               buffer=buffer, offset=offset))
                self.layout["blocks"].append((offset, len(ts)))
                offset += 8 * rows * len(ts)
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
        return self.times_of(0, self._n)

    def times_of(self, start: int, stop: int) -> list[float]:
        """The times of recorded rows ``start`` to ``stop`` (excluded), s."""
        return step_times(self._ks[start:stop], self.info.start_time, self.info.step_size)

    def where(self, name: str) -> tuple[int, int] | None:
        """``(block, column)`` of ``slave.output`` in the storage (see :attr:`layout`), or None
        if it was not recorded."""
        return self._where.get(name)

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


def step_times(ks, start_time: float, step_size: float) -> list[float]:
    """The times of step numbers ``ks``, s: ``start_time + k step_size`` rounded to 1e-9 s."""
    # k dt carries binary round-off (3.0220000000000002); 1e-9 s is far below any step
    return [round(start_time + k * step_size, 9) for k in ks.tolist()]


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
    bit (``float(text)`` is the recorded double). :class:`CsvStream` writes the same bytes while
    the run steps."""
    import pyarrow as pa

    path = Path(path)
    with pa.OSFile(str(path), "wb") as sink:
        sink.write(csv_header(recorder))
        write_table(arrow_rows(recorder, 0, len(recorder)), sink)
    return path


def csv_header(recorder: Recorder) -> bytes:
    """The first line of :func:`write_csv`'s file: ``time`` and the recorded names."""
    return (",".join(["time", *(_quoted(name) if "," in name or '"' in name else name
                                for name in recorder.names)]) + "\n").encode("utf-8")


def arrow_rows(recorder: Recorder, start: int, stop: int):
    """Recorded rows ``start`` to ``stop`` (excluded) as a pyarrow table: the time, then the
    columns in ``names`` order (see :func:`_arrow_column`). About 2 us per row of 110 outputs,
    holding the interpreter lock (a float block is transposed once, its rows taken as they
    are)."""
    import numpy as np
    import pyarrow as pa

    columns = [pa.array(recorder.times_of(start, stop), type=pa.float64())]
    kinds = iter(recorder.types)
    for block in recorder._blocks:
        part = block[start:stop]
        if part.dtype == object:
            columns += [_arrow_column(part[:, j], next(kinds)) for j in range(part.shape[1])]
        else:
            columns += [_arrow_column(row, next(kinds)) for row in np.ascontiguousarray(part.T)]
    return pa.Table.from_arrays(columns, names=[f"c{i}" for i in range(len(columns))])


def write_table(table, sink) -> None:
    """Append :func:`arrow_rows`' ``table`` to ``sink`` as CSV lines (no header); pyarrow
    formats and writes outside the interpreter lock."""
    import pyarrow.csv as pacsv

    if table.num_rows:
        pacsv.write_csv(table, sink, pacsv.WriteOptions(include_header=False,
                                                        quoting_style="needed"))


#: recorded rows per chunk of :class:`CsvStream` (2 s of a flight at 1 ms)
CHUNK_ROWS = 2000
#: the smallest chunk of :class:`CsvStream`'s last ones
TAIL_ROWS = 100


class CsvStream(Observer):
    """``results.csv`` written while the run steps, by one thread beside the master.

    An observer placed after its :class:`Recorder` (it reads the rows the recorder has stored).
    ``start`` creates the file and writes the header; every ``chunk_rows`` recorded rows become
    a pyarrow table in the master's thread (:func:`arrow_rows`, 3-5 ms for 2000 rows) and go to
    a writer thread, which formats and appends them outside the interpreter lock
    (:func:`write_table`, 70-80 ms), so on a second core the file is written while the master
    steps; ``finish`` hands over the rest and :meth:`close` waits for the thread and closes the
    file. The last ``2 chunk_rows`` rows the run is planned for go in halving chunks (1000,
    500, ... rows, at least :data:`TAIL_ROWS`): what the writer has left after the last step is
    a chunk of at most ``TAIL_ROWS``, not one of up to ``chunk_rows`` (the 30-75 ms a run then
    waited for). (Converting in the writer thread too made the master wait for the lock at every
    column: 2-3 % of a run's stepping.) The file is the bytes :func:`write_csv` writes after
    the run. A filesystem error (the folder cannot be written, the disk is full) is an
    :class:`OutputFolderError`, raised by ``start`` if the file cannot be created and by
    :meth:`close` if a write failed (the run is not stopped by it)."""

    def __init__(self, recorder: Recorder, path: str | Path, chunk_rows: int = CHUNK_ROWS):
        if not isinstance(chunk_rows, int) or chunk_rows < 1:
            raise ValueError(f"chunk_rows = {chunk_rows!r} is not allowed: an integer >= 1")
        self.recorder, self.path, self.chunk_rows = recorder, Path(path), chunk_rows
        self._sink = None
        self._pool = None
        self._jobs: list = []
        self._sent = self._next = 0

    def start(self, info: RunInfo) -> None:
        import pyarrow as pa
        from concurrent.futures import ThreadPoolExecutor

        if getattr(self.recorder, "info", None) is not info:
            raise RuntimeError("CsvStream: its Recorder must be started before it (place the "
                               "stream after the recorder among the observers)")
        self.close()  # a second run on the same stream starts a new file
        with folder_errors(self.path.parent, "cannot write results.csv"):
            self._sink = pa.OSFile(str(self.path), "wb")
            self._sink.write(csv_header(self.recorder))
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="results.csv")
        self._planned = info.n_steps // self.recorder.interval + 1  # rows of a whole run
        self._sent, self._next = 0, self._boundary(0)

    def _boundary(self, n: int) -> int:
        """The row count at which the chunk after row ``n`` goes to the writer."""
        left = self._planned - n
        if left > 2 * self.chunk_rows:
            return n + self.chunk_rows
        return n + max(min(TAIL_ROWS, self.chunk_rows), left // 2)

    def observe(self, k: int, t: float, outputs: Sequence[list]) -> None:
        if self.recorder._n >= self._next:
            self._send()
        return None

    def _send(self) -> None:
        n = len(self.recorder)
        if n > self._sent and self._pool is not None:
            table = arrow_rows(self.recorder, self._sent, n)
            self._jobs.append(self._pool.submit(write_table, table, self._sink))
        self._sent, self._next = n, self._boundary(n)

    def finish(self, result: RunResult) -> None:
        self._send()  # the recorder has stored its last row (it finishes first)

    def close(self) -> None:
        """Wait for the writer, close the file; raise :class:`OutputFolderError` if a write
        failed. Again: nothing."""
        if self._pool is None:
            return
        error = None
        try:
            for job in self._jobs:
                try:
                    job.result()
                except OSError as e:  # the rows after a failed chunk are not meaningful
                    error = error or e
            self._sink.close()
        except OSError as e:
            error = error or e
        finally:
            self._pool.shutdown()
            self._pool, self._jobs = None, []
        if error is not None:
            with folder_errors(self.path.parent, "cannot write results.csv"):
                raise error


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

