"""What the campaign tests share: the 6-case test spec, its table without the timing columns,
a Dask cluster the test starts, the worker hooks (module level: workers import them by name)
and the checks of a campaign folder after a fault."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from quadfdi.orchestrator.campaign import TIMING_COLUMNS, read_table, run_campaign

TESTS = Path(__file__).resolve().parent
IDS = [f"c{i:04d}" for i in range(6)]
ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ROOT / "ssp" / "scenarios" / "square_nominal.json"
VENV_BIN = Path(sys.executable).parent

#: 6 short cases: losses of rotors 1 and 2 at 50 % and 100 % at 1 s, two fault-free gusts
SPEC = {
    "description": "test sweep",
    "base": str(NOMINAL),
    "seed": 11,
    "end": 2.5,
    "blocks": [
        {"name": "faults", "grid": {"fault.rotor": [1, 2], "fault.loe": [0.5, 1.0]},
         "fixed": {"fault.time": 1.0}},
        {"name": "gusts",
         "random": {"n": 2, "factors": {"gust.time": {"uniform": [0.5, 1.5]},
                                        "gust.direction": {"uniform": [0, 360]}}},
         "fixed": {"gust.duration": 0.5, "gust.force": 2.0, "gust.moment": 0.15}},
    ],
}


def spec_file(tmp_path: Path, name: str = "spec.json", **changes) -> Path:
    data = {k: v for k, v in {**SPEC, **changes}.items() if v is not None}
    path = tmp_path / name
    path.write_text(json.dumps(data), encoding="utf-8")
    return path


def table_rows(rows):
    """The rows without the columns that change from run to run."""
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows]


def clean_table(folder: Path):
    """The test spec's table from a clean run (in this process) in ``folder``, without
    wall_time."""
    return table_rows(run_campaign(spec_file(folder), folder / "out", workers=0, quiet=True,
                                   report=False).rows)


def logged(out: Path) -> list[str]:
    """The case ids of every record in DIR/progress.jsonl, one per line (cut lines left out)."""
    ids = []
    for line in (out / "progress.jsonl").read_text().splitlines():
        try:
            ids.append(json.loads(line)["case"])
        except ValueError:
            pass
    return ids


def complete(out: Path, clean) -> None:
    """Every case recorded exactly once, and the table on disk equal to a clean run's."""
    assert sorted(logged(out)) == IDS
    assert table_rows(read_table(out / "results.csv")) == clean


def when(condition, action, timeout: float = 90.0) -> threading.Thread:
    """Run ``action`` (in a thread) as soon as ``condition()`` holds."""
    def watch():
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if condition():
                action()
                return
            time.sleep(0.01)

    t = threading.Thread(target=watch, daemon=True)
    t.start()
    return t


def one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    return err[0]


def die_once(target: str, flag: str, task: dict) -> None:
    """A test hook: the worker running ``target`` dies (once, marked by the file ``flag``)."""
    if task["case"] == target and not os.path.exists(flag):
        Path(flag).write_text("died\n")
        os._exit(7)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stop_process(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=15)


class Cluster:
    """A Dask scheduler and ``workers`` single-threaded workers on 127.0.0.1, started by the
    test (the workers import the hooks by module name: TESTS is on their path)."""

    def __init__(self, tmp_path: Path, name: str, workers: int = 2, env: dict | None = None):
        self.address = f"tcp://127.0.0.1:{free_port()}"
        self.env = {**os.environ, "PYTHONPATH": str(TESTS), **(env or {})}
        self.procs: list[subprocess.Popen] = []
        self.logs = []
        dask = str(VENV_BIN / "dask")
        port = self.address.rsplit(":", 1)[1]
        self.scheduler = self._start([dask, "scheduler", "--host", "127.0.0.1", "--port", port,
                                      "--no-dashboard"], tmp_path / f"{name}-scheduler.log")
        for i in range(workers):
            self._start([dask, "worker", self.address, "--host", "127.0.0.1", "--nworkers", "1",
                         "--nthreads", "1", "--no-dashboard", "--death-timeout", "20",
                         "--local-directory", str(tmp_path / f"{name}-w{i}"),
                         "--name", f"{name}-w{i}"], tmp_path / f"{name}-worker{i}.log")
        from dask.distributed import Client

        with Client(self.address, timeout=60) as client:
            client.wait_for_workers(workers, timeout=90)

    def _start(self, args, log: Path) -> subprocess.Popen:
        f = log.open("w")
        self.logs.append(f)
        p = subprocess.Popen(args, stdout=f, stderr=subprocess.STDOUT, start_new_session=True,
                             env=self.env, cwd=log.parent)
        self.procs.append(p)
        return p

    def stop(self) -> None:
        for p in reversed(self.procs):
            stop_process(p)
        for f in self.logs:
            f.close()
