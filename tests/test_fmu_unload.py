"""Unloading an FMU leaves pythonfmu 0.7's interpreter state empty, so that process exit does not
write into freed memory.

pythonfmu 0.7 keeps a static ``std::shared_ptr<PyState>`` in its library. At exit its destructor
runs first and then the library's destructor resets the destroyed shared_ptr again, decrementing
a use count in freed memory: now and then glibc then aborts the process at exit with "corrupted
double-linked list" (exit 134 after every result was written; one cosim run in 40-60 on the
project's machine). Our native layer (fmus/native/quadfdi_fmi2.c) resets the shared_ptr itself
from an atexit handler that runs before pythonfmu's (at exit, or when the host unloads the FMU),
leaving both of pythonfmu's calls an empty shared_ptr. This test reads that shared_ptr in the
loaded library: set while the FMU is instantiated, empty once the host unloaded the FMU.
"""
from __future__ import annotations

import ctypes
import shutil
import subprocess
from pathlib import Path

import pytest

import pythonfmu
from quadfdi.orchestrator.slaves.fmu import FmuSlave

pytestmark = [pytest.mark.integration]

INNER = "libpythonfmu-export.so"
SYMBOL = "_ZN12_GLOBAL__N_17pyStateE"  # (anonymous namespace)::pyState


def _symbol_offset() -> int:
    library = Path(pythonfmu.__file__).parent / "resources" / "binaries" / "linux64" / INNER
    nm = shutil.which("nm")
    assert nm, "nm (binutils, beside the C compiler that builds the FMUs' native layer)"
    out = subprocess.run([nm, str(library)], capture_output=True, text=True, check=True).stdout
    for line in out.splitlines():
        fields = line.split()
        if len(fields) == 3 and fields[2] == SYMBOL:
            return int(fields[0], 16)
    raise AssertionError(f"{SYMBOL} not in {library}: another pythonfmu than 0.7?")


def _base(folder: str) -> int:
    """Load address of the FMU's copy of pythonfmu's library (it stays mapped when unloaded:
    our layer never closes it)."""
    for line in Path("/proc/self/maps").read_text().splitlines():
        fields = line.split(maxsplit=5)
        if len(fields) == 6 and folder in fields[5] and INNER in fields[5] \
                and int(fields[2], 16) == 0:
            return int(fields[0].split("-")[0], 16)
    raise AssertionError(f"{INNER} of {folder} is not mapped")


def test_unloading_an_fmu_empties_pythonfmus_state(fmus):
    offset = _symbol_offset()
    s = FmuSlave("wind", fmus["wind"])
    folder = str(s._unzip)
    s.setup(0.0, 1.0)
    s.enter_initialization()
    s.exit_initialization()
    s.do_step(0.0, 1e-3)
    state = _base(folder) + offset
    live = ctypes.string_at(state, 16)
    assert live != bytes(16), "an instantiated FMU holds pythonfmu's PyState"
    s.terminate()  # fmi2FreeInstance, then fmpy unloads our layer: its atexit handler runs
    assert ctypes.string_at(state, 16) == bytes(16), \
        "pythonfmu's shared_ptr<PyState> is still set: its exit handlers would free it twice"
