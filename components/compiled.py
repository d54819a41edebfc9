"""The components' compiled twins: pure dynamics functions written out a second time in C
(``components/_native.c``), operation for operation, so that they return the very same doubles
as the Python (tests/test_native.py compares them bit for bit).

The package's installation builds them where a C compiler is (pyproject.toml, ext-modules), and
the FMUs ship them beside the Python; where they are missing (no compiler, another platform) the
import fails and every component runs its Python. The Python stays the reference: the equations
are read there. ``QUADFDI_NATIVE=0`` in the environment makes the components step their Python
even where the twins are built (to measure them, or to rule them out).

* ``plant_advance``: :func:`.plant.advance`;
* ``detector_observe``: the observers and estimates of :meth:`.detector.FaultDetector.step`
  (eqs. 33, 40-42), without the command delay and the decision.
"""
from __future__ import annotations

import os

try:
    from . import _native as twins
except ImportError:  # built without a C compiler, or another platform's FMU
    twins = None

#: whether the components step with their compiled twins
NATIVE = twins is not None and os.environ.get("QUADFDI_NATIVE", "1") != "0"
