"""The plots of a run drawn beside it, on the machine's other core.

After the stepping, matplotlib's import (0.6-0.9 s on the project's machine) and the five figures
of :func:`.plots.write_plots` (about 1.1 s) used to run one after the other, and after the
writing of results.csv: together more than a third of a 20 s flight's stepping. A
:class:`PlotProcess` started before the master steps is a child process (a fresh interpreter
that inherits nothing from a process holding FMU instances) that imports matplotlib
and the plot module while the run steps. Started with the layout (``PlotProcess(layout)``: the
arguments known before the run, the title and the planned time axis), it also builds the
figures without their data (:class:`.plots.Layout`) and draws them once, then waits. After the
run :meth:`PlotProcess.submit` sends it the recorded columns through a pipe, the caller writes
results.csv meanwhile, and the child adds the data and draws the figures in two forked halves
(:data:`HALVES`) at once, and exits as soon as it has answered. The figures are drawn by the
same code with the same matplotlib as in the caller, so the files are the same bytes
(tests/test_plots_process.py). Whatever goes wrong in the helper (it could not start, died, or
raised), :meth:`PlotProcess.result` returns None and the caller draws in its own process: the
plots never go missing because of it; a layout it could not build is built by the job.

The layout drawn beforehand leaves 0.5 s of the five figures' 0.75-0.95 s of CPU (a 30 s
flight) to after the run, 0.25 s a half, and the exit without the interpreter's teardown saves
its 0.25 s: the wait after a 30 s flight went from 0.71-0.98 s to 0.30-0.53 s (fastest of 4
runs, in 3 rounds on the shared machine: 3 s of one busy core, then the job of a recorded 30 s
flight); about 0.04 s of it is the job's transfer and unpickling, the rest the halves.
"""
from __future__ import annotations

import os
import pickle
import subprocess
import sys
import traceback
from pathlib import Path
from typing import Any

__all__ = ["PlotProcess", "RecordedColumns", "HALVES", "TIMEOUT", "worth_it"]

#: s to wait for the helper's answer after the job was sent (the figures of a 30 s flight take
#: under a second: a helper this late is stuck, and the run draws the plots itself)
TIMEOUT = 120.0

#: the figures of write_plots in two groups of about the same drawing time after the run, one
#: per process: CPU s on a warmed layout for a 30 s flight, flight_path 0.11 + fault_estimates
#: 0.08 + thrust_yaw 0.06, and residuals 0.20 + fault_flags 0.05
HALVES = (("flight_path.png", "fault_estimates.png", "thrust_yaw.png"),
          ("fault_flags.png", "residuals.png"))


def worth_it() -> bool:
    """A second core to draw on, and a platform that forks (the halves)."""
    return (os.cpu_count() or 1) >= 2 and hasattr(os, "fork")


class RecordedColumns:
    """What the plot functions read of a :class:`.observers.Recorder` (``times``, ``names``,
    ``types``, ``array``, ``column``) for the columns ``names`` (default all), from plain
    arrays: it pickles in one piece."""

    def __init__(self, recorder, names=None):
        self.times = recorder.times
        keep = set(recorder.names if names is None else names)
        pairs = [(n, k) for n, k in zip(recorder.names, recorder.types) if n in keep]
        self.names = [n for n, _ in pairs]
        self.types = [k for _, k in pairs]
        self._arrays = {n: recorder.array(n) for n in self.names}

    def array(self, name: str):
        """The column's recorded array, or None if it was not recorded."""
        return self._arrays.get(name)

    def column(self, name: str):
        from .observers.recorder import _typed

        a = self._arrays.get(name)
        if a is None:
            return None
        return _typed(a, self.types[self.names.index(name)])


class PlotProcess:
    """One helper process for one run's plots: :meth:`submit` once, then :meth:`result`.

    The helper is ``python -c`` of :func:`serve` (not multiprocessing: its ``spawn`` would import
    the caller's main module again, which re-runs a script without a ``__main__`` guard); the
    layout and the job go to its stdin and the answer comes back on its stdout, all pickled."""

    def __init__(self, layout: dict | None = None):
        """``layout``: the arguments of :class:`.plots.Layout` for the figures of the job to
        come, sent at once: the helper builds them (and draws them once, empty) while the run
        steps."""
        self._proc = None
        # one thread per library pool: the helper forks (a BLAS pool would not survive it)
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1",
                   MKL_NUM_THREADS="1")
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-c", "from quadfdi.orchestrator.plot_process import serve; "
                                       "serve()"],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                env=env)
        except OSError:  # no helper: the caller draws itself
            self._proc = None
        if layout is not None:
            self._send(("layout", layout))

    def _send(self, message) -> bool:
        if self._proc is None:
            return False
        try:
            pickle.dump(message, self._proc.stdin, protocol=pickle.HIGHEST_PROTOCOL)
            self._proc.stdin.flush()
            return True
        except (OSError, ValueError, pickle.PicklingError):
            self.close()
            return False

    def submit(self, function: str, recorder, out: str | Path, *,
               columns: list[str] | None = None, **kwargs: Any) -> bool:
        """Send the job ``plots.<function>(recorder, out, **kwargs)`` with the recorded
        ``columns`` it reads (default all); False if the helper is gone (then draw here)."""
        if not self._send((function, RecordedColumns(recorder, columns), str(out), kwargs)):
            return False
        try:
            self._proc.stdin.close()
            return True
        except OSError:
            self.close()
            return False

    def result(self, timeout: float | None = None) -> list[Path] | None:
        """The files the helper wrote, or None when it failed or took longer than ``timeout``
        s (default :data:`TIMEOUT`; draw here then)."""
        if self._proc is None:
            return None
        proc = self._proc
        timeout = TIMEOUT if timeout is None else timeout
        try:
            proc.stdin = None  # closed by submit; communicate only reads
            answer, _ = proc.communicate(timeout=timeout)
            status, payload = pickle.loads(answer)
        except subprocess.TimeoutExpired:
            proc.kill()
            status, payload = "error", f"the plot process took more than {timeout:g} s"
        except Exception:  # noqa: BLE001 - it died or said nothing readable
            status, payload = "error", f"the plot process ended (exit {proc.poll()})"
        self.close()
        if status != "ok":
            print(f"quadfdi: plots drawn in this process ({payload})", file=sys.stderr)
            return None
        return [Path(p) for p in payload]

    def close(self) -> None:
        proc, self._proc = self._proc, None
        if proc is None:
            return
        for f in (proc.stdin, proc.stdout):
            try:
                if f is not None:
                    f.close()
            except (OSError, ValueError):
                pass
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def serve() -> None:
    """The helper: import while the parent steps, build and draw once the layout if one comes
    first, then draw the one job read from stdin and write the answer to stdout.

    It ends with ``os._exit``: the interpreter's teardown of matplotlib and the figures (about
    0.25 s on the project's machine) came after the answer, and the run waited for it (the
    answer is read at the end of stdout, and the process is reaped)."""
    from . import plots

    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: F401 - loaded now
    from matplotlib.figure import Figure  # noqa: F401

    stdin, layout = sys.stdin.buffer, None
    try:
        message = pickle.load(stdin)
        if message[0] == "layout":
            try:
                layout = plots.Layout(**message[1])
                layout.warm()
            except Exception:  # noqa: BLE001 - the job then builds its own figures
                layout = None
            message = pickle.load(stdin)
    except EOFError:
        os._exit(0)  # the run ended without plots
    try:
        function, rec, out, kwargs = message
        if layout is not None and function == "write_plots":
            kwargs = dict(kwargs, layout=layout)
        answer = ("ok", [str(p) for p in _draw(plots, function, rec, out, kwargs)])
    except BaseException as e:  # noqa: BLE001 - reported to the parent, which draws itself
        answer = ("error", "".join(traceback.format_exception_only(type(e), e)).strip())
    sys.stdout.buffer.write(pickle.dumps(answer))
    sys.stdout.buffer.flush()
    os._exit(0)


def _draw(plots, function: str, rec, out: str, kwargs: dict) -> list:
    draw = getattr(plots, function)
    if function != "write_plots" or not hasattr(os, "fork"):
        return draw(rec, out, **kwargs)
    first, second = HALVES
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the second half, in a forked copy of this (single-threaded) helper
        os.close(read)
        code = 0
        try:
            done = draw(rec, out, only=second, **kwargs)
            os.write(write, "\n".join(str(p) for p in done).encode())
        except BaseException as e:  # noqa: BLE001
            os.write(write, f"\0{type(e).__name__}: {e}".encode())
            code = 1
        finally:
            os._exit(code)
    os.close(write)
    try:
        mine = draw(rec, out, only=first, **kwargs)
    finally:
        chunks = []
        while True:
            b = os.read(read, 65536)
            if not b:
                break
            chunks.append(b)
        os.close(read)
        os.waitpid(pid, 0)
    text = b"".join(chunks).decode()
    if text.startswith("\0"):
        raise RuntimeError(f"second half of the plots: {text[1:]}")
    theirs = [Path(p) for p in text.split("\n") if p]
    order = {name: n for n, name in enumerate(plots.FIGURES)}
    return sorted(mine + theirs, key=lambda p: order.get(Path(p).name, len(order)))
