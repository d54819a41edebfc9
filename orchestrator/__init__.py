"""The co-simulation side: the system (SSP), scenarios, slaves, the master, its manipulator and
observers, runs, campaigns and the command line.

Dependencies run one way: :mod:`.system` (SSP readers) -> :mod:`.scenario` -> :mod:`.slaves`,
:mod:`.manipulator` -> :mod:`.master` -> :mod:`.observers` -> :mod:`.run` -> :mod:`.campaign`,
:mod:`.paper_cases` -> :mod:`.cli`; everything here may use ``components`` and ``fmus``, never
the other way round.
"""
from .errors import InputFileError, NotAvailableError, QuadfdiError, SlaveError
from .master import Master, Observer, RunInfo, RunResult
from .run import run_scenario
from .scenario import Scenario, load_scenario
from .slaves import InProcessSlave, Slave
from .system import SystemStructure, load_ssd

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
