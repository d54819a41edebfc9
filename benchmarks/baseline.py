"""Before / after, side by side: this tree and another commit's, each in child processes.

Used by ``cosim_speed.py`` and ``campaign_speed.py`` (``--baseline REF``). :func:`export` writes
commit REF's files (``git archive``) into ``DIR/quadfdi`` so that ``PYTHONPATH=DIR`` imports that
commit's package instead of this checkout's; :func:`fmus` builds its FMUs with its own build code.
:func:`child` runs a snippet of Python under either tree and returns what it printed last as
JSON. The caller alternates the trees (A B A B) so that a change in the machine's load falls on
both.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

__all__ = ["ROOT", "export", "fmus", "child"]

ROOT = Path(__file__).resolve().parents[1]


def export(ref: str, dest: Path) -> Path:
    """Commit ``ref`` of this repository as an importable tree: returns the folder to put on
    PYTHONPATH (``dest``, holding ``quadfdi/``)."""
    pkg = dest / "quadfdi"
    pkg.mkdir(parents=True, exist_ok=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", ref], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(pkg)], input=archive, check=True)
    _build_twins(pkg)
    return dest


def _build_twins(pkg: Path) -> None:
    """The exported tree's compiled twins (``components/_native.c``, when it has them, with the
    other sources its pyproject.toml names), built in place with that tree's pyproject.toml
    settings, as its installation would: without them a tree that has them would be measured
    running its Python."""
    import tomllib

    source = pkg / "components" / "_native.c"
    if not source.is_file():
        return
    config = tomllib.loads((pkg / "pyproject.toml").read_text())
    ext = config["tool"]["setuptools"]["ext-modules"][0]
    code = ("from setuptools import Extension, setup\n"
            f"setup(name='twins', ext_modules=[Extension('components._native', "
            f"{ext.get('sources', ['components/_native.c'])!r}, py_limited_api=True, "
            f"extra_compile_args={ext.get('extra-compile-args', [])!r})], "
            "script_args=['-q', 'build_ext', '--inplace'])\n")
    subprocess.run([sys.executable, "-c", code], cwd=pkg, check=True, capture_output=True)


def _env(tree: Path | None) -> dict:
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = str(tree) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def fmus(tree: Path | None, folder: Path) -> Path:
    """The FMUs of ``tree`` (None: this checkout) in ``folder``, built by that tree's code when
    missing or stale."""
    child(tree, f"from quadfdi.fmus.build import ensure_fmus\nensure_fmus({str(folder)!r})\n"
          "print('{}')")
    return folder


def child(tree: Path | None, code: str) -> dict:
    """Run ``code`` in a new Python under ``tree`` (None: this checkout); its last line of
    output, parsed as JSON. Raises RuntimeError with its stderr when it fails."""
    which = "this checkout" if tree is None else str(tree)
    done = subprocess.run([sys.executable, "-c", code], env=_env(tree), capture_output=True,
                          text=True, cwd=ROOT)
    if done.returncode != 0:
        raise RuntimeError(f"benchmark child under {which} failed:\n{done.stderr[-3000:]}")
    lines = done.stdout.strip().splitlines()
    if not lines:
        raise RuntimeError(f"benchmark child under {which} printed nothing")
    return json.loads(lines[-1])
