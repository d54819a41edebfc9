"""The co-simulation side: system structure (SSD), scenarios, slaves, the master, observers.

Modules: :mod:`.ssd` (read an SSP 1.0 system), :mod:`.scenario` (scenario files),
:mod:`.slaves` (slave interface, in-process slave), :mod:`.master` (the fixed-step master),
:mod:`.observers` and :mod:`.plots` (results), :mod:`.engine` (run a scenario), :mod:`.cli`.
"""
from .engine import run_scenario
from .errors import InputFileError, NotAvailableError, QuadfdiError, SlaveError
from .master import Master, Observer, RunInfo, RunResult
from .scenario import Scenario, load_scenario
from .slaves import InProcessSlave, Slave
from .ssd import SystemStructure, load_ssd

__all__ = [
    "run_scenario",
    "load_scenario",
    "load_ssd",
    "Scenario",
    "SystemStructure",
    "Master",
    "Observer",
    "RunInfo",
    "RunResult",
    "Slave",
    "InProcessSlave",
    "QuadfdiError",
    "InputFileError",
    "SlaveError",
    "NotAvailableError",
]
