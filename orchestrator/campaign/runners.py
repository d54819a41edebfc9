"""Where a campaign's cases run: a local pool of spawned processes, or a Dask cluster.

Both take the tasks as an iterator (at most a window of them is in flight, so that memory does
not grow with the campaign), call ``on_result(result, attempts)`` in the main process as each
case finishes, and return an :class:`Outcome`: the cases the infrastructure did not finish and
why, and why the run stopped early, if it did. Such cases get no result (no row): the next run
of the campaign runs them.

* Local pool: a worker process that dies mid-case has its case run again, alone in a new pool
  (so that a death is charged to the case that caused it, not to the others running then); a
  case whose worker died :data:`MAX_ATTEMPTS` times is left unfinished; a pool that keeps
  breaking outside any case stops the run. Each worker ends itself when the main process is gone
  (:func:`.worker.watch_parent`).
* Dask: the scheduler reruns the tasks of a dead worker itself; a task that errs anyway (e.g.
  ``KilledWorker``: its workers kept dying; cancelled) is left unfinished and the others go on;
  a lost scheduler stops the run at once.
"""
from __future__ import annotations

import asyncio
import contextlib
import logging
import multiprocessing
import os
import uuid
from collections import deque
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Iterator

from ...components.errors import one_line
from ..errors import QuadfdiError
from .worker import run_case, watch_parent

__all__ = ["MAX_ATTEMPTS", "Outcome", "run_local", "run_dask"]

#: runs of one case in a local pool whose worker died, before the case is left unfinished
MAX_ATTEMPTS = 3
#: tasks in flight on a Dask cluster at a time
DASK_WINDOW = 1000


@dataclass
class Outcome:
    """``unfinished``: {case id: why} of the cases given up in this run (they have no result);
    ``stopped``: why the run ended before it gave every task a chance, or None."""

    unfinished: dict[str, str] = field(default_factory=dict)
    stopped: str | None = None


def run_local(tasks: Iterable[dict], workers: int, on_result: Callable[[dict, int], None],
              marker_dir: Path, max_attempts: int = MAX_ATTEMPTS) -> Outcome:
    """Run ``tasks`` on a spawn pool of ``workers`` processes, at most two per worker in
    flight. A pool broken by a dying worker is replaced and its unfinished tasks run again. The
    cases that were running when it broke (their markers in ``marker_dir``) are suspects: each
    runs again alone (a pool of one), where a death is its own; a case whose worker died
    ``max_attempts`` times, the last time alone, is left unfinished. ``on_result`` raising ends
    the run (the pool's running cases end first)."""
    ctx = multiprocessing.get_context("spawn")
    source: Iterator[dict] = iter(tasks)
    retry: deque[dict] = deque()
    alone: deque[dict] = deque()
    deaths: dict[str, int] = {}
    outcome = Outcome()
    breaks_outside_cases = 0

    def next_task() -> dict | None:
        return retry.popleft() if retry else next(source, None)

    while True:
        if alone:
            one = [alone.popleft()]
            size = 1
            broken, back = _pool_run(ctx, 1, lambda: one.pop() if one else None, on_result,
                                     deaths)
            if not broken:
                continue
        else:
            size = max(1, workers)
            broken, back = _pool_run(ctx, size, next_task, on_result, deaths)
            if not broken:  # it ran until there were no more tasks
                return outcome
        suspects = [t for t in back if (marker_dir / t["case"]).exists()]
        retry.extendleft(reversed([t for t in back if t not in suspects]))
        for t in suspects:
            cid = t["case"]
            (marker_dir / cid).unlink()
            deaths[cid] = deaths.get(cid, 0) + 1
            if size == 1 and deaths[cid] >= max_attempts:
                outcome.unfinished[cid] = f"the worker process died running it {deaths[cid]} times"
            else:
                alone.append(t)
        if not suspects:
            breaks_outside_cases += 1
            if breaks_outside_cases >= max_attempts:  # dying outside any case: give up
                outcome.stopped = (f"the local worker pool broke {breaks_outside_cases} "
                                   "times outside any case")
                return outcome


def _pool_run(ctx, size: int, next_task: Callable[[], dict | None],
              on_result: Callable[[dict, int], None], deaths: dict[str, int]
              ) -> tuple[bool, list[dict]]:
    """Run tasks from ``next_task`` (None: no more) on a new pool of ``size`` workers, at most
    two per worker in flight, until there are no more or the pool breaks; return (broken, the
    tasks taken but not finished)."""
    pool = ProcessPoolExecutor(max_workers=size, mp_context=ctx, initializer=watch_parent,
                               initargs=(os.getpid(),))
    inflight: dict = {}
    back: list[dict] = []
    broken = False
    try:
        while True:
            while not broken and len(inflight) < 2 * size:
                t = next_task()
                if t is None:
                    break
                try:
                    inflight[pool.submit(run_case, t)] = t
                except BrokenProcessPool:
                    back.append(t)
                    broken = True
            if not inflight:
                break
            done, _ = wait(inflight, return_when=FIRST_COMPLETED)
            for f in done:
                t = inflight.pop(f)
                try:
                    res = f.result()
                except BrokenProcessPool:
                    broken = True
                    back.append(t)
                    continue
                on_result(res, deaths.get(t["case"], 0) + 1)
    except BaseException:
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)
    return broken, back


def run_dask(tasks: Iterable[dict], address: str, on_result: Callable[[dict, int], None],
             timeout: float = 20.0, window: int = DASK_WINDOW) -> Outcome:
    """One Dask task per case on the cluster at ``address`` (at most ``window`` in flight),
    gathered as completed."""
    try:
        from dask.distributed import Client, as_completed as dask_completed
        from distributed.client import FutureCancelledError
    except ImportError as e:  # pragma: no cover - a dependency
        raise QuadfdiError(f"--scheduler needs dask[distributed] ({e})") from None
    host, port = _host_port(address)
    if host is not None:  # fail fast when nothing listens there
        import socket

        try:
            socket.create_connection((host, port), timeout=min(timeout, 5.0)).close()
        except OSError as e:
            raise QuadfdiError(f"cannot connect to the Dask scheduler at {address!r}: "
                               f"{type(e).__name__}: {e}") from None
    try:
        client = Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as e:
        raise QuadfdiError(f"cannot connect to the Dask scheduler at {address!r}: "
                           f"{type(e).__name__}: {e}") from None
    token = uuid.uuid4().hex[:8]
    source: Iterator[dict] = iter(tasks)
    outcome = Outcome()
    inflight: dict[str, tuple] = {}
    pending = dask_completed([], loop=client.loop)

    def submit_next() -> None:
        t = next(source, None)
        if t is not None:
            f = client.submit(run_case, t, key=f"quadfdi-case-{t['case']}-{token}", pure=False)
            inflight[f.key] = (f, t)
            pending.add(f)

    try:
        for _ in range(window):
            submit_next()
        for f in pending:
            _, t = inflight.pop(f.key)
            try:
                res = f.result()
            except (Exception, asyncio.CancelledError) as e:
                lost = client.status != "running" or (
                    isinstance(e, FutureCancelledError)
                    and "connection-lost" in str(getattr(e, "reason", "") or e))
                if lost:
                    why = getattr(e, "reason", None) or f"{type(e).__name__}: {one_line(e)}"
                    outcome.stopped = f"the Dask scheduler at {address} was lost ({why})"
                    break
                first = one_line(e).split(". ", 1)[0]  # KilledWorker goes on with advice
                outcome.unfinished[t["case"]] = f"dask: {type(e).__name__}: {first}"
            else:
                on_result(res, 1)
            finally:
                f.release()
            submit_next()
    finally:
        with _quiet("distributed"), contextlib.suppress(Exception, asyncio.CancelledError):
            client.close(timeout=5 if outcome.stopped else None)
    return outcome


@contextlib.contextmanager
def _quiet(package: str):
    """Hold back the log records of a package's loggers (a Dask client closed while it tries
    to reconnect to a lost scheduler logs tracebacks; the run reports the loss in one line)."""
    names = [n for n in list(logging.root.manager.loggerDict)
             if n == package or n.startswith(package + ".")]
    loggers = [logging.getLogger(n) for n in names]
    was = [log.disabled for log in loggers]
    for log in loggers:
        log.disabled = True
    try:
        yield
    finally:
        for log, d in zip(loggers, was):
            log.disabled = d


def _host_port(address: str) -> tuple[str | None, int]:
    """(host, port) of a tcp:// address, else (None, 0)."""
    scheme, _, rest = address.partition("://")
    if scheme != "tcp":
        return None, 0
    host, _, port = rest.rpartition(":")
    try:
        return host.strip("[]") or "127.0.0.1", int(port.split("/")[0])
    except ValueError:
        raise QuadfdiError(f"scheduler address {address!r} is not allowed: tcp://HOST:PORT") \
            from None
