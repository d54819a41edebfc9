"""Where a campaign's cases run: a local pool of spawned processes, or a Dask cluster.

Both call ``on_result(result, attempts)`` in the main process as each case finishes. A worker
process that dies mid-case in the local pool: its case runs again in a new pool (up to
:data:`MAX_ATTEMPTS` times, then a ``failed`` row); on a Dask cluster the scheduler reruns the
tasks of a dead worker itself.
"""
from __future__ import annotations

import multiprocessing
import uuid
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Callable

from ..errors import QuadfdiError
from .worker import failed_row, run_case

__all__ = ["MAX_ATTEMPTS", "run_local", "run_dask"]

#: runs of one case in a local pool whose worker died, before the case is given up as failed
MAX_ATTEMPTS = 3


def run_local(tasks: list[dict], workers: int, on_result: Callable[[dict, int], None],
               marker_dir: Path, max_attempts: int) -> None:
    """Run ``tasks`` on a spawn pool; a pool broken by a dying worker is replaced and the
    unfinished tasks resubmitted (a task that was running when the pool broke counts an attempt;
    after ``max_attempts`` it becomes a failed row)."""
    ctx = multiprocessing.get_context("spawn")
    remaining = {t["case"]: t for t in tasks}
    attempts = {t["case"]: 0 for t in tasks}
    breaks = 0
    while remaining:
        pool = ProcessPoolExecutor(max_workers=max(1, min(workers, len(remaining))),
                                   mp_context=ctx)
        broken = False
        try:
            futures = {pool.submit(run_case, t): cid for cid, t in remaining.items()}
            for f in as_completed(futures):
                cid = futures[f]
                try:
                    res = f.result()
                except BrokenProcessPool:
                    broken = True
                    continue
                del remaining[cid]
                on_result(res, attempts[cid] + 1)
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)
            raise
        pool.shutdown(wait=True)
        if not broken:
            break
        breaks += 1
        suspects = [cid for cid in remaining if (marker_dir / cid).exists()]
        for cid in suspects:
            (marker_dir / cid).unlink()
            attempts[cid] += 1
            if attempts[cid] >= max_attempts:
                del remaining[cid]
                row = failed_row(f"the worker process died running this case "
                                  f"({attempts[cid]} attempts)")
                on_result({"case": cid, "row": row, "pid": None}, attempts[cid])
        if not suspects and breaks >= max_attempts:  # dying outside any case: give up
            for cid in list(remaining):
                del remaining[cid]
                on_result({"case": cid, "row": failed_row("the worker pool kept breaking"),
                           "pid": None}, attempts[cid])


def run_dask(tasks: list[dict], address: str, on_result: Callable[[dict, int], None],
              timeout: float = 20.0) -> None:
    """One Dask task per case on the cluster at ``address``, gathered as completed."""
    try:
        from dask.distributed import Client, as_completed as dask_completed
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
    try:
        futures = {}
        for t in tasks:
            f = client.submit(run_case, t, key=f"quadfdi-case-{t['case']}-{token}", pure=False)
            futures[f.key] = (f, t["case"])
        for f in dask_completed([f for f, _ in futures.values()], loop=client.loop):
            cid = futures[f.key][1]
            try:
                res = f.result()
            except Exception as e:  # e.g. KilledWorker: the task's workers kept dying
                res = {"case": cid, "row": failed_row(f"dask: {type(e).__name__}: {e}"),
                       "pid": None}
            f.release()
            on_result(res, 1)
    finally:
        client.close()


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
