"""FMUs unpacked once per content (:mod:`quadfdi.orchestrator.slaves.unpacked`): one folder per
SHA-256 of the archive, shared by every instance and run, another for other bytes; whole or not
at all (an emptied entry is unpacked again, a copy renamed in by another process first is used);
the entries used last kept; an FMU that can be instantiated only once per process, or no cache,
gets a folder of its own, removed with its instance. The runs on the cache give the same results
as without it."""
from __future__ import annotations

import hashlib
import os
import shutil
import time
import zipfile
from pathlib import Path

import pytest

from quadfdi.orchestrator.slaves import unpacked as U
from quadfdi.orchestrator.slaves.fmu import FmuSlave


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    root = tmp_path / "cache"
    monkeypatch.setenv(U.CACHE_ENV, str(root))
    return root


def _variant(fmu: Path, dest: Path, comment: bytes = b"", once: bool = False) -> Path:
    """A copy of ``fmu`` with other bytes (a zip comment), or saying it can be instantiated
    only once per process."""
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as out:
        for info in src.infolist():
            data = src.read(info)
            if once and info.filename == "modelDescription.xml":
                data = data.replace(b'canBeInstantiatedOnlyOncePerProcess="false"',
                                    b'canBeInstantiatedOnlyOncePerProcess="true"')
                assert b'canBeInstantiatedOnlyOncePerProcess="true"' in data
            out.writestr(info, data)
        out.comment = comment
    return dest


def test_one_folder_per_content_shared_by_every_instance(fmus, cache, tmp_path):
    first, shared = U.unpack(fmus["wind"], "wind")
    again, _ = U.unpack(fmus["wind"], "wind")
    assert shared and first == again
    assert first == cache / hashlib.sha256(fmus["wind"].read_bytes()).hexdigest()
    assert (first / "modelDescription.xml").is_file()
    other, _ = U.unpack(_variant(fmus["wind"], tmp_path / "wind.fmu", b"rebuilt"), "wind")
    assert other != first and other.parent == cache
    # two instances of the FMU on the one folder, which outlives them
    a, b = FmuSlave("a", fmus["wind"]), FmuSlave("b", fmus["wind"])
    assert a._unzip == b._unzip == str(first)
    for s in (a, b):
        s.setup(0.0, 1.0)
        s.enter_initialization()
        s.exit_initialization()
        s.do_step(0.0, 1e-3)
    every = list(range(len(a.output_names)))
    assert a.get_outputs(every) == b.get_outputs(every)
    a.terminate()
    b.terminate()
    assert (first / "modelDescription.xml").is_file()


def test_an_emptied_entry_is_unpacked_again(fmus, cache):
    folder, _ = U.unpack(fmus["trajectory"], "trajectory")
    (folder / "modelDescription.xml").unlink()
    again, _ = U.unpack(fmus["trajectory"], "trajectory")
    assert again == folder and (folder / "modelDescription.xml").is_file()


def test_a_copy_another_process_renamed_in_first_is_used(fmus, cache, monkeypatch):
    import fmpy

    entry = cache / hashlib.sha256(fmus["trajectory"].read_bytes()).hexdigest()
    real = fmpy.extract

    def racing(filename, unzipdir=None, include=None):  # the other process wins the rename
        real(filename, unzipdir=str(entry))
        (entry / "theirs").write_text("")
        return real(filename, unzipdir=unzipdir)

    monkeypatch.setattr(fmpy, "extract", racing)
    folder, shared = U.unpack(fmus["trajectory"], "trajectory")
    assert shared and folder == entry and (folder / "theirs").exists()
    assert [p.name for p in cache.iterdir()] == [entry.name]  # our copy is gone


def test_the_entries_used_last_are_kept(fmus, cache, tmp_path, monkeypatch):
    monkeypatch.setattr(U, "KEEP", 2)
    paths = [_variant(fmus["wind"], tmp_path / f"w{i}.fmu", str(i).encode()) for i in range(3)]
    first, _ = U.unpack(paths[0], "wind")
    second, _ = U.unpack(paths[1], "wind")
    os.utime(first, (time.time() - 60, time.time() - 60))
    os.utime(second, (time.time() - 120, time.time() - 120))  # used before the first
    dead = cache / ".unpacking-dead"
    young = cache / ".unpacking-young"
    for p in (dead, young):
        p.mkdir()
    os.utime(dead, (time.time() - 2 * 3600, time.time() - 2 * 3600))
    third, _ = U.unpack(paths[2], "wind")
    assert sorted(p.name for p in cache.iterdir()) == sorted([first.name, third.name,
                                                              young.name])


@pytest.mark.parametrize("why", ["no cache", "once per process"])
def test_an_instance_of_its_own_unpacks_its_own_copy(fmus, cache, tmp_path, monkeypatch, why):
    path = fmus["wind"]
    if why == "no cache":
        monkeypatch.setenv(U.CACHE_ENV, "0")
    else:
        path = _variant(fmus["wind"], tmp_path / "wind.fmu", once=True)
    s = FmuSlave("wind", path)
    folder = Path(s._unzip)
    assert not s._shared and folder.parent != cache and (folder / "modelDescription.xml").exists()
    s.terminate()
    assert not folder.exists()
    if why == "no cache":
        assert not cache.exists() or not any(cache.iterdir())
    else:  # its model description, read from the cache's copy, says it needs one of its own
        assert [p.name for p in cache.iterdir()] == [U._sha256(path)]


def test_a_cached_fmu_keeps_its_model_description_read(fmus, cache, monkeypatch):
    """The second instance of an FMU in the cache reads no XML: fmpy's model description,
    pickled beside the entry, is the one read the first time."""
    import fmpy

    first = FmuSlave("wind", fmus["wind"])
    kept = list(Path(first._unzip).glob(".model-description-fmpy-*.pickle"))
    assert len(kept) == 1
    first.terminate()

    def refuse(*a, **k):
        raise AssertionError("read again")

    monkeypatch.setattr(fmpy, "read_model_description", refuse)
    again = FmuSlave("wind", fmus["wind"])
    assert again.output_names == first.output_names and again.input_names == first.input_names
    again.terminate()
    kept[0].write_bytes(b"not a pickle")  # unreadable: read from the archive again
    monkeypatch.undo()
    third = FmuSlave("wind", fmus["wind"])
    assert third.output_names == first.output_names
    third.terminate()


def test_a_cache_that_cannot_be_written_is_no_cache(fmus, tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv(U.CACHE_ENV, str(blocker / "cache"))  # under a file: cannot be created
    assert U.cache_folder() is None
    folder, shared = U.unpack(fmus["wind"], "wind")
    assert not shared and (folder / "modelDescription.xml").exists()
    shutil.rmtree(folder)


def test_runs_on_the_cache_give_the_results_of_runs_without(fmus, cache, tmp_path, monkeypatch):
    from mocks import short_hover_loss
    from quadfdi.orchestrator.run import run_scenario

    scenario = short_hover_loss(tmp_path, end=0.3, onset=0.1)
    fmu_dir = next(iter(fmus.values())).parent
    files = []
    for run, setting in enumerate([str(cache), str(cache), "0"]):  # unpacked, cached, own
        monkeypatch.setenv(U.CACHE_ENV, setting)
        out = tmp_path / f"run{run}"
        run_scenario(scenario, engine="cosim", out=out, quiet=True, plots=False, fmu_dir=fmu_dir)
        files.append((out / "results.csv").read_bytes())
    assert files[0] == files[1] == files[2]
    assert len(list(cache.iterdir())) == 6  # the six FMUs, unpacked once


def test_the_default_cache_is_beside_the_installed_fmus_not_in_them(tmp_path, monkeypatch):
    monkeypatch.delenv(U.CACHE_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert U.cache_folder() == tmp_path / "quadfdi" / "unpacked"
    monkeypatch.setenv(U.CACHE_ENV, "0")
    assert U.cache_folder() is None
