"""Campaigns never lose a case to their folder: a small tmpfs made read-only or full mid-run, a
write refused, ``--out`` naming a file, another spec's folder; each test checks the message and
exit code, that every case is in the progress log exactly once, and that the final table equals
a clean run's (but ``wall_time``). Where a tmpfs cannot be mounted (not root, no
CAP_SYS_ADMIN), the filesystem tests raise the same OSError from the progress log's writer
instead (see :class:`SmallDisk`)."""
from __future__ import annotations

import errno
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from quadfdi.orchestrator.campaign import read_progress, run_campaign
from quadfdi.orchestrator.campaign.folder import CampaignFolder, folder_errors
from quadfdi.orchestrator.campaign.progress_log import ProgressLog
from quadfdi.orchestrator.cli import main
from campaign_helpers import IDS, clean_table, complete, logged, one_line, spec_file, when

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    return clean_table(tmp_path_factory.mktemp("clean"))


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
    assert sorted(logged(out)) == sorted(kept)  # none twice, none unfinished


def test_a_disk_that_fills_mid_run(tmp_path, disk, capsys, clean):
    """ENOSPC after two cases: one line, exit 2, the finished cases kept; with space again, the
    same command finishes the campaign."""
    spec, out = spec_file(tmp_path), disk.root / "out"
    out.mkdir()
    # a long line cut short by an earlier run (the reader skips it) brings the log near the end
    # of its first page: the record after the disk is full needs a new one (small writes into
    # space a file already has still succeed on a full disk)
    (out / "progress.jsonl").write_text("x" * 2800)
    when(_records(out, 2), disk.fill)
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--workers", "1"]) == 2
    _stopped_part_way(one_line(capsys), out, "No space left on device")
    disk.free()
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    complete(out, clean)


def test_a_read_only_folder(tmp_path, disk, capsys, clean):
    """Read-only at the start, an existing folder and a new one: one line, exit 2, nothing
    written; writable again, the same command runs the campaign."""
    spec, out = spec_file(tmp_path), disk.root / "out"
    out.mkdir()
    disk.read_only()
    assert main(["sweep", str(spec), "--out", str(out), "--quiet"]) == 2
    assert one_line(capsys).startswith(f"quadfdi sweep: error: {out}: cannot lock the campaign "
                                        "folder (campaign.lock): [Errno 30] Read-only file "
                                        "system")
    if disk.real:
        assert main(["sweep", str(spec), "--out", str(out / "new"), "--quiet"]) == 2
        assert one_line(capsys) == (f"quadfdi sweep: error: {out / 'new'}: cannot create the "
                                     f"campaign folder: [Errno 30] Read-only file system: "
                                     f"'{out / 'new'}'")
        assert list(out.iterdir()) == []
    disk.read_only(False)
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    complete(out, clean)


@pytest.mark.parametrize("code", [errno.EROFS, errno.EACCES])
def test_a_write_refused_mid_run(tmp_path, capsys, monkeypatch, clean, code):
    """The progress log's writer raising EROFS (a folder turned read-only: Linux refuses the
    remount while the run has files open for writing) or EACCES (as root, a chmod would not stop
    a write) after two cases: one line, exit 2, the finished cases kept; then the same command
    finishes the campaign."""
    spec, out = spec_file(tmp_path), tmp_path / "out"
    fault = []
    _raise_from_writers(monkeypatch, lambda: fault[0] if fault else None)
    when(_records(out, 2), lambda: fault.append(code))
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--workers", "1"]) == 2
    _stopped_part_way(one_line(capsys), out, os.strerror(code))
    monkeypatch.undo()
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    complete(out, clean)


def test_out_naming_a_file(tmp_path, capsys):
    spec = spec_file(tmp_path)
    file = tmp_path / "results.txt"
    file.write_text("not a folder\n")
    assert main(["sweep", str(spec), "--out", str(file), "--quiet"]) == 2
    assert one_line(capsys) == (f"quadfdi sweep: error: {file}: is not a folder (a file of "
                                 "that name exists): the campaign needs a folder (--out DIR)")
    assert main(["sweep", str(spec), "--out", str(file / "sub"), "--quiet"]) == 2
    assert one_line(capsys) == (f"quadfdi sweep: error: {file / 'sub'}: cannot create the "
                                 f"campaign folder: [Errno 20] Not a directory: "
                                 f"'{file / 'sub'}'")
    assert file.read_text() == "not a folder\n"


def test_another_specs_folder_is_refused_unless_restart(tmp_path, capsys, clean):
    """A folder records its spec's digest: another spec's folder is refused (exit 2, both
    named); --restart clears its cases and progress and starts over."""
    spec, out = spec_file(tmp_path), tmp_path / "out"
    other = spec_file(tmp_path, "other.json", seed=12, description="another")
    run_campaign(other, out, workers=0, quiet=True, report=False)
    theirs = json.loads((out / "campaign.json").read_text())["spec_digest"]
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--workers", "1"]) == 2
    line = one_line(capsys)
    assert line.startswith(f"quadfdi sweep: error: {out}: it holds the campaign of another spec "
                           f"({other}, 6 cases, digest {theirs}; this spec {spec} has digest ")
    assert line.endswith("start over in it with --restart (its cases and progress are removed)"
                         ", or use another --out")
    (out / "cases" / "c0099.json").write_text("{}")  # a case file of the other spec's
    (out / "notes.txt").write_text("mine\n")
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--workers", "1",
                 "--restart"]) == 0
    complete(out, clean)
    assert sorted(p.stem for p in (out / "cases").iterdir()) == IDS
    assert (out / "notes.txt").read_text() == "mine\n"  # not a campaign file: left alone
    # the same spec written differently (its description, YAML) is the same campaign
    same = tmp_path / "same.yaml"
    same.write_text(json.dumps({**json.loads(spec.read_text()), "description": "new words"}))
    assert main(["sweep", str(same), "--out", str(out), "--quiet", "--workers", "1"]) == 0
