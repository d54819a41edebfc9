"""The plots of a run drawn beside it, on the machine's other core.

After the stepping, matplotlib's import (0.6-0.9 s on the project's machine) and the five figures
of :func:`.plots.write_plots` (about 1.1 s) used to run one after the other, and after the
writing of results.csv: together more than a third of a 20 s flight's stepping. A
:class:`PlotProcess` started before the master steps is a child process (a fresh interpreter
that inherits nothing from a process holding FMU instances) that imports matplotlib and the plot
module while the run steps, then forks the process of the second half of the figures
(:data:`HALVES`, :class:`_Half`). Started with the layout (``PlotProcess(layout)``: the
arguments known before the run, the title and the planned time axis), each of the two builds its
figures without their data (:class:`.plots.Layout`) and draws them once, then waits.

The run's :class:`.observers.Recorder` keeps its numbers in memory the helper shares
(:meth:`PlotProcess.allocate`: a ``memfd``, or an unlinked temporary file, inherited by the
helper as a file descriptor). On a machine with a core to spare (:func:`early_worth_it`), once
:data:`EARLY_AT` of the run's steps are recorded, the observer :class:`EarlyDrawing` asks the
helper (:meth:`PlotProcess.early`) to draw, from the
rows so far, the part of every figure under the data (:mod:`.plots_early`: panels, shading,
axes, ticks and labels); each of the two processes draws its figures' part and builds the
figures the job will draw on, unless the run is nearly over by then (:data:`TOO_LATE`). After
the run :meth:`PlotProcess.submit` sends where the columns lie (:class:`SharedColumns`, a few
hundred bytes; the values themselves, pickled, for a recording elsewhere), the caller writes
results.csv's last rows meanwhile, and the two processes map the memory, add the data and draw
their figures at once, from their early images where those still fit (the same pixels either
way); the helper exits as soon as it has answered. The figures are drawn by the same code with the same matplotlib as in the caller, so
the files are the same bytes (tests/test_plots_process.py). Whatever goes wrong in the helper
(it could not start, died, or raised), :meth:`PlotProcess.result` returns None and the caller
draws in its own process: the plots never go missing because of it; a layout it could not build
is built by the job.

Measured for a 30 s flight (the layouts drawn beforehand leave 0.5 s of the five figures'
0.75-0.95 s of CPU to after the run, 0.25 s a half; the exit without the interpreter's teardown
saves its 0.25 s): sending the 9 MB of recorded columns through the pipe took 0.03-0.12 s of
the run's tail, before the helper could start drawing.
"""
from __future__ import annotations

import os
import pickle
import subprocess
import sys
import traceback
from pathlib import Path
from typing import Any

from .shared_recording import TOO_LATE, RecordedColumns, SharedColumns, SharedMemory

__all__ = ["PlotProcess", "EarlyDrawing", "RecordedColumns", "SharedColumns", "HALVES",
           "TIMEOUT", "EARLY_AT", "TOO_LATE", "worth_it", "early_worth_it"]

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


def early_worth_it() -> bool:
    """A third core for the early drawing (:class:`EarlyDrawing`): while the master steps on
    one core, results.csv's writer and the helper's start take most of another. On the
    project's 2-core machine the early drawing cut the plots' wait after a 30 s flight from
    0.25 to 0.14 s, but slowed the stepping by as much (its CPU taken from the writer's core,
    and so from the master's): the whole run's time was unchanged within the noise (paired
    medians -0.08, -0.04 and +0.14 s over 5, 4 and 8 alternating rounds), so it is left off
    there."""
    return (os.cpu_count() or 1) >= 3


class EarlyDrawing:
    """An observer placed after the recorder: once :data:`EARLY_AT` of the planned steps are
    recorded, it asks the helper to draw the figures' part under the data
    (:meth:`PlotProcess.early`, with ``kwargs()``: the job's arguments as planned)."""

    def __init__(self, helper: "PlotProcess", recorder, columns: list[str], kwargs):
        """``kwargs(stop_time)``: the job's arguments for a run that stops at ``stop_time``."""
        self.helper, self.recorder, self.columns, self.kwargs = helper, recorder, columns, kwargs
        self._at = -1

    def start(self, info) -> None:
        import numpy as np

        from .observers.recorder import step_times

        self._at = int(EARLY_AT * info.n_steps)
        # the last recorded time, and the stop time of a completed run (the master's)
        self._end = step_times(np.array([info.n_steps]), info.start_time, info.step_size)[0]
        self._stop = info.step_time(info.n_steps)

    def observe(self, k: int, t: float, outputs) -> None:
        if k == self._at and self._at > 0:
            self.helper.early(self.recorder, self._end, self.columns, **self.kwargs(self._stop))
        return None

    def finish(self, result) -> None:
        pass


#: the share of a run's steps after which the helper draws the figures' part under the data
EARLY_AT = 0.75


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
        #: after :meth:`result`: the figures the helper drew from their early images
        self.drawn_early = 0
        # one thread per library pool: the helper forks (a BLAS pool would not survive it)
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1",
                   MKL_NUM_THREADS="1")
        try:
            self._shared = SharedMemory()
        except OSError:
            self._shared = None
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-c", "from quadfdi.orchestrator.plot_process import serve; "
                                       "serve()"],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                env=env, pass_fds=() if self._shared is None else (self._shared.fd,))
        except OSError:  # no helper: the caller draws itself
            self._proc = None
        if layout is not None:
            self._send(("layout", layout))

    def allocate(self, size: int):
        """A recorder's ``allocate``: ``size`` bytes of memory the helper can map, or None
        (no helper, or already given: the recorder keeps its storage)."""
        if self._proc is None or self._shared is None:
            return None
        try:
            return self._shared.allocate(size)
        except OSError:
            return None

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

    def early(self, recorder, end: float, columns: list[str], **kwargs: Any) -> bool:
        """Ask the helper to draw the part of ``plots.write_plots``' figures under the data from
        the rows ``recorder`` holds now (:mod:`.plots_early`), the time axes to ``end`` s and
        ``kwargs`` as the job's will be; only for a recording in the shared memory (False
        otherwise, or if the helper is gone)."""
        shared = self._shared_columns(recorder, columns)
        return shared is not None and self._send(("early", shared, end, kwargs))

    def _shared_columns(self, recorder, columns: list[str] | None):
        """``columns`` of ``recorder`` (default all) as where they lie in the memory shared with
        the helper (:class:`SharedColumns`), or None: the recorder keeps its storage elsewhere,
        or one of them shares a block with a String."""
        shared = self._shared
        if shared is None or shared.memory is None or recorder.buffer is not shared.memory \
                or not SharedColumns.possible(recorder, recorder.names if columns is None
                                              else columns):
            return None
        return SharedColumns(recorder, shared.fd, columns)

    def submit(self, function: str, recorder, out: str | Path, *,
               columns: list[str] | None = None, **kwargs: Any) -> bool:
        """Send the job ``plots.<function>(recorder, out, **kwargs)`` with the recorded
        ``columns`` it reads (default all); False if the helper is gone (then draw here).

        A recorder whose storage is the memory shared with the helper (``allocate=``
        :meth:`allocate`) is sent as where the columns lie (:class:`SharedColumns`), any other
        as the columns' values (:class:`RecordedColumns`)."""
        sent = self._shared_columns(recorder, columns) or RecordedColumns(recorder, columns)
        if not self._send((function, sent, str(out), kwargs)):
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
            status, payload, *more = pickle.loads(answer)
            self.drawn_early = more[0] if more else 0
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
        if self._shared is not None:
            self._shared.close()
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
    """The helper: import while the parent steps, fork the process of the second half
    (:class:`_Half`), build and draw once this half's figures if a layout comes first, then
    draw the one job read from stdin, the second half beside, and write the answer to stdout.

    It ends with ``os._exit``: the interpreter's teardown of matplotlib and the figures (about
    0.25 s on the project's machine) came after the answer, and the run waited for it (the
    answer is read at the end of stdout, and the process is reaped)."""
    from . import plots

    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: F401 - loaded now
    from matplotlib.figure import Figure  # noqa: F401

    stdin = sys.stdin.buffer
    try:
        message = pickle.load(stdin)
    except EOFError:
        os._exit(0)  # the run ended without plots
    arguments = message[1] if message[0] == "layout" else None
    half = _Half(plots, arguments) if hasattr(os, "fork") else None
    layout = _layout(plots, arguments, HALVES[0] if half is not None else None)
    early = None
    try:
        if arguments is not None:
            message = pickle.load(stdin)
        if message[0] == "early":
            if half is not None and not message[1].nearly_over():
                half.send(message)
                early, layout = _early(plots, message, arguments, layout, HALVES[0])
            message = pickle.load(stdin)
    except EOFError:
        os._exit(0)
    try:
        function, rec, out, kwargs = message
        if function == "write_plots" and half is not None and half.send(message):
            if isinstance(rec, SharedColumns):
                rec.attach()
            mine = plots.write_plots(rec, out, only=HALVES[0],
                                     **dict(kwargs, layout=layout, early=early))
            order = {name: n for n, name in enumerate(plots.FIGURES)}
            drawn = sorted(mine + half.result(), key=lambda p: order.get(p.name, len(order)))
        else:
            if function == "write_plots" and half is None:
                kwargs = dict(kwargs, layout=layout)
            drawn = getattr(plots, function)(rec, out, **kwargs)
        answer = ("ok", [str(p) for p in drawn],
                  (early.drawn if early is not None else 0) + (half.drawn_early if half else 0))
    except BaseException as e:  # noqa: BLE001 - reported to the parent, which draws itself
        answer = ("error", "".join(traceback.format_exception_only(type(e), e)).strip())
    if half is not None:
        half.close()
    sys.stdout.buffer.write(pickle.dumps(answer))
    sys.stdout.buffer.flush()
    os._exit(0)


def _early(plots, message, arguments: dict | None, layout, only) -> tuple:
    """The early images (:class:`.plots_early.EarlyImages`) of the figures ``only`` drawn on
    ``layout`` from the recording so far in ``message``, and the figures the job draws from
    them (built now, without the drawing a layout is warmed with: the early images hold what
    it would have made); without early images if that fails (the job then draws whole, on
    new figures: ``layout``'s may hold some of the data now)."""
    from .plots_early import EarlyImages

    _, rec, end, kwargs = message
    if layout is None:
        return None, None
    try:
        early = EarlyImages(end)
        plots.write_plots(rec, None, only=only, layout=layout, early=early, **kwargs)
        early.done()
    except Exception:  # noqa: BLE001
        early = None
    try:
        return early, plots.Layout(**dict(arguments, only=only))
    except Exception:  # noqa: BLE001
        return None, None


def _layout(plots, arguments: dict | None, only):
    """The figures ``only`` of the layout ``arguments`` built and drawn once, or None (no
    layout, or one that could not be built: the job builds its figures)."""
    if arguments is None:
        return None
    try:
        layout = plots.Layout(**(arguments if only is None else dict(arguments, only=only)))
        layout.warm()
        return layout
    except Exception:  # noqa: BLE001
        return None


class _Half:
    """The second half of :data:`HALVES`, drawn by a forked copy of the helper, forked before
    either builds its figures: each builds and warms its own while the run steps, and the job
    finds both ready, with no fork left for after the run. The copy gets the job through a
    pipe and answers the files it wrote, or the error, through another; it ends when the
    helper closes the job pipe."""

    def __init__(self, plots, arguments: dict | None):
        job_read, self._job = os.pipe()
        self._answer, answer_write = os.pipe()
        self.drawn_early = 0  # after result(): its figures drawn from their early images
        self.pid = os.fork()
        if self.pid == 0:  # the copy: stdin and stdout stay the helper's alone
            os.close(self._job)
            os.close(self._answer)
            null = os.open(os.devnull, os.O_RDWR)
            os.dup2(null, 0)
            os.dup2(null, 1)
            os._exit(_second_half(plots, arguments, job_read, answer_write))
        os.close(job_read)
        os.close(answer_write)

    def send(self, message) -> bool:
        """Give the copy the job; False if it is gone."""
        try:
            with os.fdopen(os.dup(self._job), "wb") as f:
                pickle.dump(message, f, protocol=pickle.HIGHEST_PROTOCOL)
            return True
        except (OSError, pickle.PicklingError):
            return False

    def result(self) -> list[Path]:
        """The files the copy wrote; raises if it failed or died."""
        os.close(self._job)
        self._job = -1
        chunks = []
        while True:
            b = os.read(self._answer, 65536)
            if not b:
                break
            chunks.append(b)
        text = b"".join(chunks).decode()
        if not text or text.startswith("\0"):
            raise RuntimeError(f"second half of the plots: {text[1:] or 'its process died'}")
        lines = text.split("\n")
        self.drawn_early = int(lines[0])  # of its figures, drawn from their early image
        return [Path(p) for p in lines[1:] if p]

    def close(self) -> None:
        for fd in (self._job, self._answer):
            if fd >= 0:
                os.close(fd)
        self._job = self._answer = -1
        os.waitpid(self.pid, 0)


def _second_half(plots, arguments: dict | None, job: int, answer: int) -> int:
    """The copy's life: its figures built and warmed, then the job's second half drawn;
    returns its exit code."""
    layout = _layout(plots, arguments, HALVES[1])
    early = None
    try:
        with os.fdopen(job, "rb") as f:
            message = pickle.load(f)
            if message[0] == "early":
                if not message[1].nearly_over():
                    early, layout = _early(plots, message, arguments, layout, HALVES[1])
                message = pickle.load(f)
            function, rec, out, kwargs = message
    except (EOFError, OSError, pickle.UnpicklingError):
        return 0  # no job for it
    try:
        done = plots.write_plots(rec, out, only=HALVES[1],
                                 **dict(kwargs, layout=layout, early=early))
        drawn = early.drawn if early is not None else 0
        os.write(answer, "\n".join([str(drawn), *(str(p) for p in done)]).encode())
        return 0
    except BaseException as e:  # noqa: BLE001
        os.write(answer, f"\0{type(e).__name__}: {e}".encode())
        return 1
