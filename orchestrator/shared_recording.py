"""The recording of a run as the plot helper (:mod:`.plot_process`) reads it: the columns
themselves, pickled (:class:`RecordedColumns`), or where they lie in memory the helper shares
with the recorder (:class:`SharedColumns`, on a :class:`SharedMemory`)."""
from __future__ import annotations

import mmap
import os
import tempfile

__all__ = ["RecordedColumns", "SharedColumns", "SharedMemory", "TOO_LATE"]

#: the share of the planned rows recorded from which the helper's early drawing would come too
#: late (the job is near: :meth:`SharedColumns.nearly_over`)
TOO_LATE = 0.95


def _selected(recorder, names) -> tuple[list[str], list[str]]:
    """The names among ``names`` (default all) the recorder has, in its order, and their types."""
    keep = set(recorder.names if names is None else names)
    pairs = [(n, k) for n, k in zip(recorder.names, recorder.types) if n in keep]
    return [n for n, _ in pairs], [k for _, k in pairs]


class RecordedColumns:
    """What the plot functions read of a :class:`.observers.Recorder` (``times``, ``names``,
    ``types``, ``array``, ``column``) for the columns ``names`` (default all), from plain
    arrays: it pickles in one piece."""

    def __init__(self, recorder, names=None):
        self.times = recorder.times
        self.names, self.types = _selected(recorder, names)
        self._arrays = {n: recorder.array(n) for n in self.names}

    def array(self, name: str):
        """The column's recorded array, or None if it was not recorded."""
        return self._arrays.get(name)

    def column(self, name: str):
        from .observers.recorder import _typed

        a = self.array(name)
        if a is None:
            return None
        return _typed(a, self.types[self.names.index(name)])


class SharedColumns:
    """The columns ``names`` of a :class:`.observers.Recorder` whose storage is the memory a
    :class:`PlotProcess` shares with its helper (the recorder's ``allocate``), as the plot
    functions read them (see :class:`RecordedColumns`). What is pickled is where they lie
    (the recorder's ``layout``, the rows recorded, the time axis), a few hundred bytes; the
    helper maps the memory (:meth:`attach`) and reads the values the run wrote there."""

    def __init__(self, recorder, fd: int, names=None):
        self.fd = fd
        self.names, self.types = _selected(recorder, names)
        self.rows = len(recorder)
        self.layout = recorder.layout
        self.where = {n: recorder.where(n) for n in self.names}
        self.start_time, self.step_size = recorder.info.start_time, recorder.info.step_size
        self._blocks = self._times = self._ks = None

    @staticmethod
    def possible(recorder, names) -> bool:
        """Every one of ``names`` the recorder has is in a numeric block (not with a String)."""
        blocks = recorder.layout["blocks"]
        return all(blocks[w[0]] is not None for w in map(recorder.where, names) if w is not None)

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items()
                if k not in ("_blocks", "_times", "_ks")}

    def __setstate__(self, state):
        self.__dict__.update(state, _blocks=None, _times=None, _ks=None)

    def attach(self) -> None:
        """Map the shared memory (read only) and read the time axis from it."""
        import numpy as np

        from .observers.recorder import step_times

        memory = mmap.mmap(self.fd, os.fstat(self.fd).st_size, access=mmap.ACCESS_READ)
        rows = self.layout["rows"]
        self._blocks = [None if b is None else
                        np.ndarray((rows, b[1]), dtype=np.float64, buffer=memory, offset=b[0])
                        for b in self.layout["blocks"]]
        self._ks = np.ndarray((rows,), dtype=np.int64, buffer=memory, offset=self.layout["ks"])
        self._times = step_times(self._ks[:self.rows], self.start_time, self.step_size)

    @property
    def times(self) -> list[float]:
        """The recorded times, s (as the recorder's)."""
        if self._blocks is None:
            self.attach()
        return self._times

    def nearly_over(self) -> bool:
        """The run has recorded :data:`TOO_LATE` of its planned rows by now (the recorder
        writes the step numbers, zero until a row is stored): too late to draw early."""
        if self._blocks is None:
            self.attach()
        rows = self.layout["rows"] - 1  # the planned rows and the last, end-of-run one
        return bool(self._ks[min(rows, int(TOO_LATE * rows))] > 0)

    def array(self, name: str):
        """The column's recorded values (a read-only view of the shared memory), or None if it
        was not recorded."""
        if self._blocks is None:
            self.attach()
        where = self.where.get(name)
        return None if where is None else self._blocks[where[0]][:self.rows, where[1]]

    column = RecordedColumns.column


class SharedMemory:
    """Anonymous memory a child process inherits as a file descriptor: a ``memfd`` (Linux), else
    an unlinked temporary file. :meth:`allocate` (the recorder's ``allocate``) sizes and maps it
    once; a second call returns None (that storage is the process' own)."""

    def __init__(self):
        create = getattr(os, "memfd_create", None)
        if create is not None:
            self.fd = create("quadfdi-recording", getattr(os, "MFD_CLOEXEC", 1))
        else:
            handle, name = tempfile.mkstemp(prefix="quadfdi-recording-")
            os.unlink(name)
            self.fd = handle
        self.memory = None

    def allocate(self, size: int):
        if self.memory is not None or self.fd < 0:
            return None
        os.ftruncate(self.fd, max(size, 1))
        self.memory = mmap.mmap(self.fd, max(size, 1))
        return self.memory

    def close(self) -> None:
        """Close the descriptor; the mapping lives as long as the arrays on it."""
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1
