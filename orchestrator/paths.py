"""Where the project's own files are: the system folder with its scenarios and sweeps.

``ssp/`` ships inside the package (``quadfdi/ssp`` of an installed wheel; the checkout's ``ssp/``
in an editable install), so these paths hold for both.
"""
from __future__ import annotations

from pathlib import Path

__all__ = ["SYSTEM_DIR", "SCENARIO_DIR", "SWEEP_DIR"]

#: the project's own system: SystemStructure.ssd and its parameter sets
SYSTEM_DIR = Path(__file__).resolve().parents[1] / "ssp"
#: the shipped scenarios
SCENARIO_DIR = SYSTEM_DIR / "scenarios"
#: the shipped sweep specs
SWEEP_DIR = SYSTEM_DIR / "sweeps"
