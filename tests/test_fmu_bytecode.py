"""The FMUs carry their modules' bytecode (fmus/bytecode.py): checked against the sources' hashes,
the same code when added again, and used by an interpreter that unpacks the FMU."""
from __future__ import annotations

import importlib.util
import json
import marshal
import os
import subprocess
import sys
import zipfile
from pathlib import Path

from quadfdi.fmus.build import FMU_NAMES, NAMES_FILE
from quadfdi.fmus.bytecode import add_bytecode, bytecode_name


def test_every_module_has_its_checked_hash_bytecode(fmus):
    for name in FMU_NAMES:
        with zipfile.ZipFile(fmus[name]) as zf:
            names = set(zf.namelist())
            sources = [n for n in names if n.startswith("resources/") and n.endswith(".py")]
            assert len(sources) > 20, name
            for src in sources:
                pyc = zf.read(bytecode_name(src))
                assert pyc[:4] == importlib.util.MAGIC_NUMBER, src
                assert int.from_bytes(pyc[4:8], "little") == 0b11, src  # checked hash (PEP 552)
                assert pyc[8:16] == importlib.util.source_hash(zf.read(src)), src


def test_the_bytecode_is_the_same_code_when_added_again(fmus, tmp_path):
    """The same code objects (marshal's bytes may differ between processes: it marks the objects
    it meets twice by their reference counts)."""
    source = fmus["controller"]
    with zipfile.ZipFile(source) as zf:
        plain = {i.filename: zf.read(i.filename) for i in zf.infolist()
                 if "__pycache__" not in i.filename}
        shipped = {n: zf.read(n) for n in zf.namelist() if "__pycache__" in n}
    copy = tmp_path / "controller.fmu"
    with zipfile.ZipFile(copy, "w", zipfile.ZIP_DEFLATED) as zf:
        for n, data in plain.items():
            zf.writestr(n, data)
    added = add_bytecode(copy)
    assert sorted(added) == sorted(shipped)
    with zipfile.ZipFile(copy) as zf:
        again = {n: zf.read(n) for n in added}
    for n, pyc in shipped.items():
        assert again[n][:16] == pyc[:16], n
        assert marshal.loads(again[n][16:]) == marshal.loads(pyc[16:]), n
    assert add_bytecode(copy) == []  # already there: nothing added twice


_COUNT = """
import importlib.machinery as M, json, sys
compiled = []
real = M.SourceFileLoader.source_to_code
def counting(self, data, path, *a, **k):
    compiled.append(path)
    return real(self, data, path, *a, **k)
M.SourceFileLoader.source_to_code = counting
sys.path.insert(0, sys.argv[1])
import importlib
importlib.import_module(sys.argv[2])
importlib.import_module(sys.argv[2] + "." + sys.argv[3])
print(json.dumps(compiled))
"""


def _compiled_at_import(folder: Path) -> list[str]:
    names = json.loads((folder / "resources" / NAMES_FILE).read_text())
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    out = subprocess.run([sys.executable, "-c", _COUNT, str(folder / "resources"),
                          names["components"], "controller"], capture_output=True, text=True,
                         env=env, check=True, cwd=folder)
    return json.loads(out.stdout)


def test_an_unpacked_fmu_imports_its_bytecode_and_compiles_an_edited_source(fmus, tmp_path):
    folder = tmp_path / "controller"
    with zipfile.ZipFile(fmus["controller"]) as zf:
        zf.extractall(folder)
    assert _compiled_at_import(folder) == []  # every module from its bytecode
    names = json.loads((folder / "resources" / NAMES_FILE).read_text())
    edited = folder / "resources" / names["components"] / "memo.py"
    edited.write_text(edited.read_text() + "\n# edited in the unpacked FMU\n")
    assert [Path(p).name for p in _compiled_at_import(folder)] == ["memo.py"]
