"""Slaves of the master: the interface, a component in this process, an FMU over fmpy.

One interface (:class:`Slave`, libcosim's ``slave``) with two kinds behind it:
:class:`InProcessSlave` (a component object) and :class:`FmuSlave` (any FMI 2.0 co-simulation
FMU through fmpy); :mod:`.locate` finds an SSD element's FMU.
"""
from .base import Slave
from .inprocess import InProcessSlave

__all__ = ["Slave", "InProcessSlave", "FmuSlave"]


def __getattr__(name: str):
    if name == "FmuSlave":  # imports fmpy: only when asked for
        from .fmu import FmuSlave
        return FmuSlave
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
