"""The system description, read one way: XML helpers -> parameter sets (``.ssv``) -> system
structure (``.ssd``) -> archive (``.ssp``).

:func:`load_ssd` reads a folder holding ``SystemStructure.ssd``, an ``.ssd`` file or an ``.ssp``
archive into a :class:`SystemStructure`; :func:`pack_ssp` writes an archive.
"""
from .connectors import check_connectors
from .ssd import SSD_FILE, SystemStructure, load_ssd
from .ssv import ParameterSet, apply_parameter_sets, load_ssv

__all__ = ["SSD_FILE", "SystemStructure", "load_ssd", "check_connectors", "ParameterSet",
           "load_ssv", "apply_parameter_sets"]
