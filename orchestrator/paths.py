"""Where the project's own files are: the system folder with its scenarios and sweeps.

``ssp/`` ships inside the package (``quadfdi/ssp`` of an installed wheel; the checkout's ``ssp/``
in an editable install), so these paths hold for both.
"""
from __future__ import annotations

from pathlib import Path

__all__ = ["SYSTEM_DIR", "SCENARIO_DIR", "SWEEP_DIR", "shipped", "resolve"]

#: the project's own system: SystemStructure.ssd and its parameter sets
SYSTEM_DIR = Path(__file__).resolve().parents[1] / "ssp"
#: the shipped scenarios
SCENARIO_DIR = SYSTEM_DIR / "scenarios"
#: the shipped sweep specs
SWEEP_DIR = SYSTEM_DIR / "sweeps"


def shipped(folder: Path) -> list[str]:
    """The names (file stems) of the shipped files in ``folder``."""
    return sorted(p.stem for p in folder.glob("*.json"))


def resolve(path: str | Path, folder: Path) -> Path:
    """``path`` if it exists; else, for a bare name such as ``square_rotor2_loss``, the shipped
    file of that name in ``folder``; else ``path`` unchanged (its reader reports it missing)."""
    p = Path(path)
    if p.exists() or p.parent != Path("."):
        return p
    for candidate in (folder / p.name, folder / f"{p.name}.json"):
        if candidate.is_file():
            return candidate
    return p
