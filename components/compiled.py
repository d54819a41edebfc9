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
  (eqs. 33, 40-42), without the command delay and the decision;
* ``detector_bounds``: the moving windows and adaptive bounds of eqs. (38)-(39), Flag1 and
  Flag2 (:meth:`.detector.FaultDetector._bounds`), on the :class:`.decision.Window` objects;
* ``sensors_step``: the channel loop of :meth:`.sensors.Sensors.step` (latency buffers, bias
  drift, white noise), with CPython's ``random.Random.gauss`` written out in C on each
  generator's own ``random()``. Python's ``random`` module is part of the interpreter, not of
  this project, so the twin is used only where it agrees with the running interpreter's
  ``gauss``, checked at import on 64 draws and the generator's state (:data:`GAUSS_AGREES`).
"""
from __future__ import annotations

import os
import random

try:
    from . import _native as twins
except ImportError:  # built without a C compiler, or another platform's FMU
    twins = None

#: whether the components step with their compiled twins
NATIVE = twins is not None and os.environ.get("QUADFDI_NATIVE", "1") != "0"


def _gauss_agrees() -> bool:
    """The twin's Gaussian draws and generator state against this interpreter's
    ``random.Random.gauss(0.0, 1.0)``, bit for bit."""
    import struct

    mine, theirs = random.Random(20261221), random.Random(20261221)
    for _ in range(64):
        if struct.pack("<d", twins.gauss(mine)) != struct.pack("<d", theirs.gauss(0.0, 1.0)):
            return False
    return mine.getstate() == theirs.getstate()


#: whether the twin's Gaussian draws are this interpreter's (the sensors step with their twin
#: where NATIVE and this hold)
GAUSS_AGREES = twins is not None and _gauss_agrees()
