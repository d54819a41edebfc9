"""FMU slaves for the master: where each SSD component's FMU comes from, and building them.

An SSD component's ``source`` (``resources/plant.fmu``) is looked up next to the SSD first (as in
an unpacked ``.ssp``); for the project's own ``ssp/`` folder, whose FMUs are build products, it
falls back to ``build/fmus/<name>.fmu`` of the checkout, building the FMUs there when one is
missing (``make fmus`` / ``quadfdi build`` do the same ahead of time).
"""
from __future__ import annotations

from pathlib import Path

from .errors import InputFileError

__all__ = ["BUILD_DIR", "locate_fmu", "fmu_slaves"]

BUILD_DIR = Path(__file__).resolve().parents[1] / "build" / "fmus"


def locate_fmu(system, element, fmu_dir: Path | None = None, build: bool = True) -> Path:
    """The FMU file of ``element`` of the SSD ``system``; builds the project's FMUs if needed."""
    root = Path(getattr(system, "root", None) or Path(system.file).parent)
    here = root / element.source
    if here.is_file():
        return here
    stem = Path(element.source).stem
    folder = Path(fmu_dir) if fmu_dir is not None else BUILD_DIR
    candidate = folder / f"{stem}.fmu"
    if not candidate.is_file() and build:
        from ..fmus.build import build_fmus

        build_fmus(folder)
    if not candidate.is_file():
        raise InputFileError(system.file, f"Component[{element.name}].source", element.source,
                             f"an FMU next to the SSD or in {folder}")
    return candidate


def fmu_slaves(scenario, fmu_dir: Path | None = None) -> list:
    """One :class:`.fmu_slave.FmuSlave` per SSD element, with the scenario's parameters."""
    from .fmu_slave import FmuSlave

    system = scenario.system
    paths = [locate_fmu(system, e, fmu_dir) for e in system.elements]
    slaves = []
    try:
        for e, path in zip(system.elements, paths):
            # the SSD's parameter sets first, the scenario's own parameters over them
            values = {**scenario.bound.get(e.name, {}), **scenario.parameters.get(e.name, {})}
            slaves.append(FmuSlave(e.name, path, values))
    except BaseException:
        for s in slaves:
            s.terminate()
        raise
    return slaves
