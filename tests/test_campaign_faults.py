"""Campaigns never lose a case: each fault is injected for real (processes this test starts and
kills by PID, a Dask scheduler killed mid-run, a small tmpfs made read-only or full, ``--out``
naming a file) and each test checks the message and exit code, that every case is in the
progress log exactly once, and that the final table equals a clean run's (but ``wall_time``).

Where a tmpfs cannot be mounted (not root, no CAP_SYS_ADMIN), the filesystem tests raise the
same OSError from the progress log's writer instead (see :class:`SmallDisk`)."""
from __future__ import annotations

import errno
import functools
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from quadfdi.orchestrator.campaign import EXIT_PENDING, read_progress, read_table, run_campaign
from quadfdi.orchestrator.campaign import campaign as campaign_module
from quadfdi.orchestrator.campaign.folder import CampaignFolder, folder_errors
from quadfdi.orchestrator.campaign.progress_log import ProgressLog
from quadfdi.orchestrator.cli import main
from test_campaign import VENV_BIN, _free_port, _spec, _stop, _table

pytestmark = pytest.mark.slow
TESTS = Path(__file__).resolve().parent
IDS = [f"c{i:04d}" for i in range(6)]


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """The test spec's table from a clean run (in this process), without wall_time."""
    d = tmp_path_factory.mktemp("clean")
    return _table(run_campaign(_spec(d), d / "out", workers=0, quiet=True, report=False).rows)


def _logged(out: Path) -> list[str]:
    """The case ids of every record in DIR/progress.jsonl, one per line (cut lines left out)."""
    ids = []
    for line in (out / "progress.jsonl").read_text().splitlines():
        try:
            ids.append(json.loads(line)["case"])
        except ValueError:
            pass
    return ids


def _complete(out: Path, clean) -> None:
    """Every case recorded exactly once, and the table on disk equal to a clean run's."""
    assert sorted(_logged(out)) == IDS
    assert _table(read_table(out / "results.csv")) == clean


def _when(condition, action, timeout: float = 90.0) -> threading.Thread:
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


def _lines(out: Path, n: int):
    p = out / "progress.jsonl"
    return lambda: p.is_file() and p.read_text().count("\n") >= n


def _with_hook(monkeypatch, hook) -> None:
    """``quadfdi sweep`` in this process with a case hook (run_campaign's test-only option)."""
    monkeypatch.setattr(campaign_module, "run_campaign",
                        functools.partial(run_campaign, case_hook=hook))


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    return err[0]


# --- hooks (module level: workers import them by name) ----------------------------------------

def die_always(target: str, task: dict) -> None:
    if task["case"] == target:
        os._exit(9)


def die_once(target: str, flag: str, task: dict) -> None:
    if task["case"] == target and not os.path.exists(flag):
        Path(flag).write_text("died\n")
        os._exit(7)


def hold(cases: tuple, gate: str, task: dict) -> None:
    """Hold these cases until the file ``gate`` exists (at most a minute)."""
    deadline = time.monotonic() + 60
    while task["case"] in cases and not os.path.exists(gate) and time.monotonic() < deadline:
        time.sleep(0.02)


# --- processes ---------------------------------------------------------------------------------

def _process_tree(pid: int) -> set[int]:
    """The descendants of ``pid`` (from /proc)."""
    parents: dict[int, int] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                stat = Path(f"/proc/{d}/stat").read_text()
            except OSError:
                continue
            parents[int(d)] = int(stat.rsplit(")", 1)[1].split()[1])
    found, frontier = set(), {pid}
    while frontier:
        frontier = {p for p, pp in parents.items() if pp in frontier} - found
        found |= frontier
    return found


def _running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"  # a zombie has ended (only its parent's wait is missing)


def _sweep_process(spec: Path, out: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "quadfdi.orchestrator.cli", "sweep",
                             str(spec), "--out", str(out), "--quiet", *args],
                            start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


def _wait_until(condition, proc: subprocess.Popen, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert proc.poll() is None, "the sweep ended before the fault could be injected"
        assert time.monotonic() < deadline, "the sweep did not get that far"
        time.sleep(0.01)


def test_killed_main_leaves_no_process_and_resumes(tmp_path, clean):
    """SIGKILL of the main process (by PID, its workers left alone): its two pool workers and
    multiprocessing's resource tracker end within seconds; the same command resumes without
    rerunning a finished case."""
    spec, out = _spec(tmp_path), tmp_path / "out"
    proc = _sweep_process(spec, out, "--workers", "2")
    try:
        _wait_until(_lines(out, 2), proc)
        tree = _process_tree(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert len(tree) >= 3, tree  # two pool workers and the resource tracker
    deadline = time.monotonic() + 10
    while any(map(_running, tree)) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [p for p in tree if _running(p)], "processes outlived their campaign"
    first = read_progress(out / "progress.jsonl")
    assert 2 <= len(first) < 6, "the campaign should have been stopped part way"
    ran = tmp_path / "ran"
    ran.mkdir()
    res = run_campaign(spec, out, workers=1, quiet=True, report=False,
                       case_hook=functools.partial(record_run, str(ran)))
    assert {p.name for p in ran.iterdir()} == set(IDS) - set(first)
    assert res.ran == 6 - len(first) and res.skipped == len(first) and res.pending == 0
    _complete(out, clean)


def record_run(folder: str, task: dict) -> None:
    Path(folder, task["case"]).write_text(str(os.getpid()))


def test_a_second_sweep_on_a_held_folder_is_refused(tmp_path, capsys, clean):
    """The folder's lock: a second sweep on it is refused naming the holder; once the holder is
    SIGKILLed, the lock is gone with it and the same command finishes the campaign."""
    spec, out = _spec(tmp_path), tmp_path / "out"
    proc = _sweep_process(spec, out, "--workers", "1")
    try:
        lock = out / "campaign.lock"
        _wait_until(lambda: lock.is_file() and lock.read_text().strip(), proc)
        code = main(["sweep", str(spec), "--out", str(out), "--quiet", "--workers", "1"])
        still_running = proc.poll() is None
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert still_running and code == 2
    line = _one_line(capsys)
    assert f"is in use by another campaign run: pid {proc.pid} on " in line
    assert "--out" in line and f"sweep {spec} --out {out}" in line and "started 20" in line
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    _complete(out, clean)


def test_a_case_whose_worker_keeps_dying_is_pending(tmp_path, capsys, monkeypatch, clean):
    """A local case that used up its attempts is not recorded: the run says it is pending (exit
    4), and the next run runs it."""
    spec, out = _spec(tmp_path), tmp_path / "out"
    monkeypatch.setattr(campaign_module, "run_campaign", functools.partial(
        run_campaign, case_hook=functools.partial(die_always, "c0002"), max_attempts=2))
    code = main(["sweep", str(spec), "--out", str(out), "--quiet", "--workers", "2"])
    assert code == EXIT_PENDING
    line = _one_line(capsys)
    assert line == (f"quadfdi sweep: incomplete: c0002: the worker process died running it 2 "
                    f"times; 5 of 6 cases are finished and kept in {out / 'progress.jsonl'}, 1 "
                    "pending: run the same command again to run them")
    assert sorted(_logged(out)) == [c for c in IDS if c != "c0002"]
    rows = {r["case"]: r for r in read_table(out / "results.csv")}
    assert rows["c0002"]["status"] == "pending"
    assert "pending 1 (not finished by the infrastructure" in (out / "summary.txt").read_text()
    monkeypatch.undo()
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    _complete(out, clean)


# --- Dask ------------------------------------------------------------------------------------

class Cluster:
    """A Dask scheduler and ``workers`` single-threaded workers on 127.0.0.1, started by the
    test (the workers import this module: hooks)."""

    def __init__(self, tmp_path: Path, name: str, workers: int = 2, env: dict | None = None):
        self.address = f"tcp://127.0.0.1:{_free_port()}"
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
            _stop(p)
        for f in self.logs:
            f.close()


@pytest.mark.integration
def test_a_lost_dask_scheduler_loses_no_case(tmp_path, capsys, monkeypatch, clean):
    """The scheduler SIGKILLed mid-run: one line, exit 4, the finished cases kept and nothing
    else recorded; the same command on a new scheduler (a new port) runs the rest."""
    spec, out = _spec(tmp_path), tmp_path / "out"
    gate = tmp_path / "gate"
    held = ("c0003", "c0004", "c0005")
    first = Cluster(tmp_path, "a")
    try:
        _with_hook(monkeypatch, functools.partial(hold, held, str(gate)))
        _when(_lines(out, 2), lambda: os.kill(first.scheduler.pid, signal.SIGKILL))
        t0 = time.monotonic()
        code = main(["sweep", str(spec), "--out", str(out), "--quiet", "--scheduler",
                     first.address])
        took = time.monotonic() - t0
    finally:
        gate.write_text("go\n")
        first.stop()
    assert code == EXIT_PENDING and took < 60
    line = _one_line(capsys)
    kept = read_progress(out / "progress.jsonl")
    assert 2 <= len(kept) <= 3 and not set(kept) & set(held)
    assert line == (f"quadfdi sweep: incomplete: the Dask scheduler at {first.address} was lost "
                    f"(scheduler-connection-lost); {len(kept)} of 6 cases are finished and kept "
                    f"in {out / 'progress.jsonl'}, {6 - len(kept)} pending: run the same command "
                    "again (--scheduler: a running one) to run them")
    assert sorted(_logged(out)) == sorted(kept)
    monkeypatch.undo()
    second = Cluster(tmp_path, "b", workers=1)
    try:
        assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--scheduler",
                     second.address]) == 0
    finally:
        second.stop()
    _complete(out, clean)


@pytest.mark.integration
def test_a_killed_dask_task_is_pending(tmp_path, capsys, monkeypatch, clean):
    """A Dask KilledWorker (here: the first death of the task's worker, allowed-failures 0) is
    not a finished case: the others finish, exit 4, and the next run runs it."""
    spec, out = _spec(tmp_path), tmp_path / "out"
    cluster = Cluster(tmp_path, "k", env={"DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "0"})
    try:
        _with_hook(monkeypatch, functools.partial(die_once, "c0001", str(tmp_path / "died")))
        code = main(["sweep", str(spec), "--out", str(out), "--quiet", "--scheduler",
                     cluster.address])
        line = _one_line(capsys)
        assert code == EXIT_PENDING and (tmp_path / "died").exists()
        assert line.startswith("quadfdi sweep: incomplete: c0001: dask: KilledWorker: "
                               "Attempted to run task 'quadfdi-case-c0001-")
        # a task queued on the same worker counts the death too (allowed-failures 0)
        pending = {r["case"] for r in read_table(out / "results.csv")
                   if r["status"] == "pending"}
        assert "c0001" in pending and len(pending) <= 3
        assert f"{6 - len(pending)} of 6 cases are finished" in line
        assert sorted(_logged(out)) == [c for c in IDS if c not in pending]
        assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--scheduler",
                     cluster.address]) == 0
    finally:
        cluster.stop()
    _complete(out, clean)


# --- the folder --------------------------------------------------------------------------------

class SmallDisk:
    """A 2 MB tmpfs at ``root`` where the machine lets the test mount one (``real``): made
    read-only by a remount (Linux refuses it while a file on it is open for writing, so only
    between runs), full by a file that takes all its space. Otherwise the same OSError (EROFS,
    ENOSPC) is raised by the folder's lock and the progress log's writer."""

    def __init__(self, root: Path, monkeypatch):
        self.root, self.fault = root, None
        root.mkdir()
        self.real = shutil.which("mount") is not None and subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(root)],
            capture_output=True).returncode == 0
        if not self.real:
            _raise_from_writers(monkeypatch, lambda: self.fault)

    def read_only(self, on: bool = True) -> None:
        if self.real:
            subprocess.run(["mount", "-o", "remount," + ("ro" if on else "rw"), str(self.root)],
                           check=True)
        self.fault = errno.EROFS if on else None

    def fill(self) -> None:
        self.fault = errno.ENOSPC
        if self.real:
            with (self.root / "filler").open("wb", buffering=0) as f:
                with pytest.raises(OSError) as e:
                    while True:
                        f.write(b"\0" * 4096)
            assert e.value.errno == errno.ENOSPC

    def free(self) -> None:
        if self.real:
            (self.root / "filler").unlink()
        self.fault = None

    def close(self) -> None:
        if self.real:
            subprocess.run(["umount", "-l", str(self.root)], check=True)


def _raise_from_writers(monkeypatch, fault) -> None:
    """The folder's lock and the progress log's writer raise ``OSError(fault())`` while
    ``fault()`` is not None (a substitute for a filesystem that raises it)."""
    def check(path):
        if fault() is not None:
            raise OSError(fault(), os.strerror(fault()), str(path))

    def append(log, record, _append=ProgressLog.append):
        check(log.path)
        _append(log, record)

    def lock(folder, _lock=CampaignFolder._lock):
        with folder_errors(folder.path, "cannot lock the campaign folder (campaign.lock)"):
            check(folder.path / "campaign.lock")
        _lock(folder)

    monkeypatch.setattr(ProgressLog, "append", append)
    monkeypatch.setattr(CampaignFolder, "_lock", lock)


@pytest.fixture
def disk(tmp_path, monkeypatch):
    d = SmallDisk(tmp_path / "disk", monkeypatch)
    yield d
    d.close()


def _records(out: Path, n: int):
    return lambda: len(read_progress(out / "progress.jsonl")) >= n


def _stopped_part_way(line: str, out: Path, strerror: str) -> None:
    """The one line of a run stopped by a filesystem error, and the cases it kept."""
    m = re.fullmatch(rf"quadfdi sweep: error: {re.escape(str(out))}: the campaign stopped on a "
                     rf"filesystem error: \[Errno \d+\] {strerror}(: '.*')?; (\d) of 6 cases are "
                     r"finished and kept in progress.jsonl: fix the folder \(free space, write "
                     r"access\) and run the same command again", line)
    assert m, line
    kept = read_progress(out / "progress.jsonl")
    assert int(m.group(2)) == len(kept) and 2 <= len(kept) < 6
    assert sorted(_logged(out)) == sorted(kept)  # none twice, none unfinished


def test_a_disk_that_fills_mid_run(tmp_path, disk, capsys, clean):
    """ENOSPC after two cases: one line, exit 2, the finished cases kept; with space again, the
    same command finishes the campaign."""
    spec, out = _spec(tmp_path), disk.root / "out"
    out.mkdir()
    # a long line cut short by an earlier run (the reader skips it) brings the log near the end
    # of its first page: the record after the disk is full needs a new one (small writes into
    # space a file already has still succeed on a full disk)
    (out / "progress.jsonl").write_text("x" * 2800)
    _when(_records(out, 2), disk.fill)
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--workers", "1"]) == 2
    _stopped_part_way(_one_line(capsys), out, "No space left on device")
    disk.free()
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    _complete(out, clean)


def test_a_read_only_folder(tmp_path, disk, capsys, clean):
    """Read-only at the start, an existing folder and a new one: one line, exit 2, nothing
    written; writable again, the same command runs the campaign."""
    spec, out = _spec(tmp_path), disk.root / "out"
    out.mkdir()
    disk.read_only()
    assert main(["sweep", str(spec), "--out", str(out), "--quiet"]) == 2
    assert _one_line(capsys).startswith(f"quadfdi sweep: error: {out}: cannot lock the campaign "
                                        "folder (campaign.lock): [Errno 30] Read-only file "
                                        "system")
    if disk.real:
        assert main(["sweep", str(spec), "--out", str(out / "new"), "--quiet"]) == 2
        assert _one_line(capsys) == (f"quadfdi sweep: error: {out / 'new'}: cannot create the "
                                     f"campaign folder: [Errno 30] Read-only file system: "
                                     f"'{out / 'new'}'")
        assert list(out.iterdir()) == []
    disk.read_only(False)
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    _complete(out, clean)


@pytest.mark.parametrize("code", [errno.EROFS, errno.EACCES])
def test_a_write_refused_mid_run(tmp_path, capsys, monkeypatch, clean, code):
    """The progress log's writer raising EROFS (a folder turned read-only: Linux refuses the
    remount while the run has files open for writing) or EACCES (as root, a chmod would not stop
    a write) after two cases: one line, exit 2, the finished cases kept; then the same command
    finishes the campaign."""
    spec, out = _spec(tmp_path), tmp_path / "out"
    fault = []
    _raise_from_writers(monkeypatch, lambda: fault[0] if fault else None)
    _when(_records(out, 2), lambda: fault.append(code))
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--workers", "1"]) == 2
    _stopped_part_way(_one_line(capsys), out, os.strerror(code))
    monkeypatch.undo()
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    _complete(out, clean)


def test_out_naming_a_file(tmp_path, capsys):
    spec = _spec(tmp_path)
    file = tmp_path / "results.txt"
    file.write_text("not a folder\n")
    assert main(["sweep", str(spec), "--out", str(file), "--quiet"]) == 2
    assert _one_line(capsys) == (f"quadfdi sweep: error: {file}: is not a folder (a file of "
                                 "that name exists): the campaign needs a folder (--out DIR)")
    assert main(["sweep", str(spec), "--out", str(file / "sub"), "--quiet"]) == 2
    assert _one_line(capsys) == (f"quadfdi sweep: error: {file / 'sub'}: cannot create the "
                                 f"campaign folder: [Errno 20] Not a directory: "
                                 f"'{file / 'sub'}'")
    assert file.read_text() == "not a folder\n"


def test_another_specs_folder_is_refused_unless_restart(tmp_path, capsys, clean):
    """A folder records its spec's digest: another spec's folder is refused (exit 2, both
    named); --restart clears its cases and progress and starts over."""
    spec, out = _spec(tmp_path), tmp_path / "out"
    other = _spec(tmp_path, "other.json", seed=12, description="another")
    run_campaign(other, out, workers=0, quiet=True, report=False)
    theirs = json.loads((out / "campaign.json").read_text())["spec_digest"]
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--workers", "1"]) == 2
    line = _one_line(capsys)
    assert line.startswith(f"quadfdi sweep: error: {out}: it holds the campaign of another spec "
                           f"({other}, 6 cases, digest {theirs}; this spec {spec} has digest ")
    assert line.endswith("start over in it with --restart (its cases and progress are removed)"
                         ", or use another --out")
    (out / "cases" / "c0099.json").write_text("{}")  # a case file of the other spec's
    (out / "notes.txt").write_text("mine\n")
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--workers", "1",
                 "--restart"]) == 0
    _complete(out, clean)
    assert sorted(p.stem for p in (out / "cases").iterdir()) == IDS
    assert (out / "notes.txt").read_text() == "mine\n"  # not a campaign file: left alone
    # the same spec written differently (its description, YAML) is the same campaign
    same = tmp_path / "same.yaml"
    same.write_text(json.dumps({**json.loads(spec.read_text()), "description": "new words"}))
    assert main(["sweep", str(same), "--out", str(out), "--quiet", "--workers", "1"]) == 0
