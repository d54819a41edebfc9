"""The master's Jacobi step over FMU slaves, compiled (``orchestrator/_kernel.c``).

A single-rate Jacobi step over FMUs is a fixed sequence of FMI calls: fmi2DoStep of every slave
in order, then the outputs of every slave (fmi2GetReal, fmi2GetInteger), then every
destination's connected inputs (fmi2SetReal, fmi2SetInteger). :class:`.master.Master` makes
them through :class:`.slaves.fmu.FmuSlave`, that is through ctypes and Python lists: 3-5 us per
FMU and step, a quarter of a cosim step of the quadrotor. The kernel makes the same calls with
the same value references and the same values, in the same order, straight through the FMUs'
function pointers, and moves the values between C arrays; only the output lists the observers
read are Python objects. An FMU cannot tell the two apart, so a run gives the same results
either way (tests/test_kernel.py).

The master uses it when every slave is an FMU whose outputs and connected inputs are Reals and
Integers, on single-rate Jacobi steps while no scenario override or bias is standing on a
connection (:mod:`.manipulator`); anything else, and a step the kernel stopped in (a status
above fmi2Warning), goes through the slaves' Python. ``QUADFDI_NATIVE=0`` switches it off with
the components' twins; without a C compiler at installation it is not built, and the master
runs as before.
"""
from __future__ import annotations

import os
from typing import Sequence

try:
    from . import _kernel
except ImportError:  # built without a C compiler
    _kernel = None

__all__ = ["ENABLED", "JacobiKernel", "jacobi_kernel"]

#: whether the master steps FMU slaves with the compiled kernel where it can
ENABLED = _kernel is not None and os.environ.get("QUADFDI_NATIVE", "1") != "0"

_FAMILY = ("Real", "Integer")
_WRAPPED = frozenset({"do_step", "get_all_outputs", "set_inputs"})


class JacobiKernel:
    """One system's compiled Jacobi step: :meth:`step` makes it, :meth:`failed` reports where
    it stopped."""

    def __init__(self, slaves: Sequence, capsule):
        self.slaves = list(slaves)
        self._capsule = capsule
        self._step = _kernel.step

    def step(self, t: float, h: float, outs: list):
        """Step every slave from t to t + h, read their outputs into ``outs`` (a new list per
        slave) and copy the connections; None, or where it stopped (see :meth:`failed`)."""
        return self._step(self._capsule, t, h, outs)

    def failed(self, stopped: tuple, t: float, h: float) -> None:
        """Raise what the slave's own call would have raised where :meth:`step` stopped
        (``stopped``, t, h as given to it): :class:`..errors.SlaveError`, or for an fmi2DoStep
        the FMU's request to end the run (:class:`..errors.TerminationRequested`; with
        ``step_completed`` the caller finishes the step through the slaves after that one)."""
        phase, who, a, b = stopped
        slave = self.slaves[who]
        if phase == 0:  # fmi2DoStep returned a = its status; b = the error count before it
            slave.step_failed(t, h, a, b)
        else:
            slave._t = t
            slave._check(f"fmi2{'Get' if phase == 1 else 'Set'}{_FAMILY[a]}", b)
        raise AssertionError(f"the kernel stopped at {stopped} with a status that passes")

    def set_time(self, t: float | None) -> None:
        """The step start the slaves' messages name (``FmuSlave._t``), as their own
        ``do_step`` would have left it."""
        for s in self.slaves:
            s._t = t


def jacobi_kernel(slaves: Sequence, stepping: Sequence, reading: Sequence,
                  copying: Sequence) -> JacobiKernel | None:
    """The kernel for a single-rate Jacobi step of ``slaves`` as :meth:`.Master._schedule`
    lays it out (``stepping``: (index, do_step, factor), ``reading``: (index, get), ``copying``:
    (destination, [(source, output)], input indices, set_inputs)); None where it does not apply
    (not built or switched off, a slave that is not an FmuSlave or whose calls are wrapped, a
    Boolean or String output or connection)."""
    from .slaves.fmu import FmuSlave

    n = len(slaves)
    # an FmuSlave as it is: one whose calls were wrapped on the instance (a test's, a
    # benchmark's timer) keeps them, stepped through its Python
    if not ENABLED or not all(type(s) is FmuSlave and not _WRAPPED.intersection(vars(s))
                              for s in slaves):
        return None
    if [w for w, _, f in stepping] != list(range(n)) or any(f != 1 for _, _, f in stepping) \
            or [w for w, _ in reading] != list(range(n)):
        return None
    specs = [s.kernel_spec() for s in slaves]
    if any(spec is None for spec in specs):
        return None
    transfers = []
    for dst, pairs, indices, _ in copying:
        batches = slaves[dst].kernel_inputs(indices)
        if batches is None:
            return None
        real_vr, real_pos, int_vr, int_pos = batches
        sources = []
        for pos, integer in ((real_pos, False), (int_pos, True)):
            flat = []
            for k in pos:
                src, out = pairs[k]
                n_real = len(specs[src][7])
                where = specs[src][9][out]
                if (where >= n_real) != integer:  # types the master's wiring would refuse
                    return None
                flat += [src, where - n_real if integer else where]
            sources.append(flat)
        transfers.append((dst, real_vr, sources[0], int_vr, sources[1]))
    return JacobiKernel(slaves, _kernel.jacobi(specs, transfers))
