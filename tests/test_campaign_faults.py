"""Campaigns never lose a case: processes this test starts and kills by PID (the main process,
a worker that keeps dying) and a Dask scheduler killed mid-run; each test checks the message and
exit code, that every case is in the progress log exactly once, and that the final table equals
a clean run's (but ``wall_time``). The folder's faults (a disk that fills, a read-only folder,
``--out`` naming a file): ``test_campaign_folder.py``."""
from __future__ import annotations

import functools
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from quadfdi.orchestrator.campaign import EXIT_PENDING, read_progress, read_table, run_campaign
from quadfdi.orchestrator.campaign import campaign as campaign_module
from quadfdi.orchestrator.cli import main
from campaign_helpers import (IDS, Cluster, clean_table, complete, die_once, logged, one_line,
                              spec_file, when)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    return clean_table(tmp_path_factory.mktemp("clean"))


def _lines(out: Path, n: int):
    p = out / "progress.jsonl"
    return lambda: p.is_file() and p.read_text().count("\n") >= n


def _with_hook(monkeypatch, hook) -> None:
    """``quadfdi sweep`` in this process with a case hook (run_campaign's test-only option)."""
    monkeypatch.setattr(campaign_module, "run_campaign",
                        functools.partial(run_campaign, case_hook=hook))


# --- hooks (module level: workers import them by name) ----------------------------------------

def die_always(target: str, task: dict) -> None:
    if task["case"] == target:
        os._exit(9)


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
    spec, out = spec_file(tmp_path), tmp_path / "out"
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
    complete(out, clean)


def record_run(folder: str, task: dict) -> None:
    Path(folder, task["case"]).write_text(str(os.getpid()))


def test_a_second_sweep_on_a_held_folder_is_refused(tmp_path, capsys, clean):
    """The folder's lock: a second sweep on it is refused naming the holder; once the holder is
    SIGKILLed, the lock is gone with it and the same command finishes the campaign."""
    spec, out = spec_file(tmp_path), tmp_path / "out"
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
    line = one_line(capsys)
    assert f"is in use by another campaign run: pid {proc.pid} on " in line
    assert "--out" in line and f"sweep {spec} --out {out}" in line and "started 20" in line
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    complete(out, clean)


def test_a_case_whose_worker_keeps_dying_is_pending(tmp_path, capsys, monkeypatch, clean):
    """A local case that used up its attempts is not recorded: the run says it is pending (exit
    4), and the next run runs it."""
    spec, out = spec_file(tmp_path), tmp_path / "out"
    monkeypatch.setattr(campaign_module, "run_campaign", functools.partial(
        run_campaign, case_hook=functools.partial(die_always, "c0002"), max_attempts=2))
    code = main(["sweep", str(spec), "--out", str(out), "--quiet", "--workers", "2"])
    assert code == EXIT_PENDING
    line = one_line(capsys)
    assert line == (f"quadfdi sweep: incomplete: c0002: the worker process died running it 2 "
                    f"times; 5 of 6 cases are finished and kept in {out / 'progress.jsonl'}, 1 "
                    "pending: run the same command again to run them")
    assert sorted(logged(out)) == [c for c in IDS if c != "c0002"]
    rows = {r["case"]: r for r in read_table(out / "results.csv")}
    assert rows["c0002"]["status"] == "pending"
    assert "pending 1 (not finished by the infrastructure" in (out / "summary.txt").read_text()
    monkeypatch.undo()
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    complete(out, clean)


# --- Dask ------------------------------------------------------------------------------------

@pytest.mark.integration
def test_a_lost_dask_scheduler_loses_no_case(tmp_path, capsys, monkeypatch, clean):
    """The scheduler SIGKILLed mid-run: one line, exit 4, the finished cases kept and nothing
    else recorded; the same command on a new scheduler (a new port) runs the rest."""
    spec, out = spec_file(tmp_path), tmp_path / "out"
    gate = tmp_path / "gate"
    held = ("c0003", "c0004", "c0005")
    first = Cluster(tmp_path, "a")
    try:
        _with_hook(monkeypatch, functools.partial(hold, held, str(gate)))
        when(_lines(out, 2), lambda: os.kill(first.scheduler.pid, signal.SIGKILL))
        t0 = time.monotonic()
        code = main(["sweep", str(spec), "--out", str(out), "--quiet", "--scheduler",
                     first.address])
        took = time.monotonic() - t0
    finally:
        gate.write_text("go\n")
        first.stop()
    assert code == EXIT_PENDING and took < 60
    line = one_line(capsys)
    kept = read_progress(out / "progress.jsonl")
    assert 2 <= len(kept) <= 3 and not set(kept) & set(held)
    assert line == (f"quadfdi sweep: incomplete: the Dask scheduler at {first.address} was lost "
                    f"(scheduler-connection-lost); {len(kept)} of 6 cases are finished and kept "
                    f"in {out / 'progress.jsonl'}, {6 - len(kept)} pending: run the same command "
                    "again (--scheduler: a running one) to run them")
    assert sorted(logged(out)) == sorted(kept)
    monkeypatch.undo()
    second = Cluster(tmp_path, "b", workers=1)
    try:
        assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--scheduler",
                     second.address]) == 0
    finally:
        second.stop()
    complete(out, clean)


@pytest.mark.integration
def test_a_killed_dask_task_is_pending(tmp_path, capsys, monkeypatch, clean):
    """A Dask KilledWorker (here: the first death of the task's worker, allowed-failures 0) is
    not a finished case: the others finish, exit 4, and the next run runs it."""
    spec, out = spec_file(tmp_path), tmp_path / "out"
    cluster = Cluster(tmp_path, "k", env={"DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "0"})
    try:
        _with_hook(monkeypatch, functools.partial(die_once, "c0001", str(tmp_path / "died")))
        code = main(["sweep", str(spec), "--out", str(out), "--quiet", "--scheduler",
                     cluster.address])
        line = one_line(capsys)
        assert code == EXIT_PENDING and (tmp_path / "died").exists()
        assert line.startswith("quadfdi sweep: incomplete: c0001: dask: KilledWorker: "
                               "Attempted to run task 'quadfdi-case-c0001-")
        # a task queued on the same worker counts the death too (allowed-failures 0)
        pending = {r["case"] for r in read_table(out / "results.csv")
                   if r["status"] == "pending"}
        assert "c0001" in pending and len(pending) <= 3
        assert f"{6 - len(pending)} of 6 cases are finished" in line
        assert sorted(logged(out)) == [c for c in IDS if c not in pending]
        assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--scheduler",
                     cluster.address]) == 0
    finally:
        cluster.stop()
    complete(out, clean)
