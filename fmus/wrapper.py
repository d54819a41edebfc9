"""The one wrapper template: the build writes it per component as ``quadfdi_<name>.py``.

pythonfmu needs one module with one Fmi2Slave class per FMU (it imports the module by name and
finds the class in it); all the wrapper does is name the component and hand over to the adapter.
"""
from __future__ import annotations

__all__ = ["wrapper_module", "wrapper_source", "class_name"]

_TEMPLATE = '''"""FMU wrapper of the {name} component: {summary}

Written by the quadfdi FMU build from its one template; importable only from an FMU's
``resources/``, where ``quadfdi_fmu.json`` names this FMU's own copies of the adapter and of the
components package.
"""
import importlib
import json
from pathlib import Path

# pythonfmu runs this file again in this namespace for every new instance (its findClass):
# the names of the first import stay, as does the class that uses them
_NAMES = globals().get("_NAMES") or json.loads(
    Path(__file__).with_name("quadfdi_fmu.json").read_text())
_adapter = importlib.import_module(_NAMES["fmu_package"] + ".adapter")
_adapter.hold_namespace(globals())  # pythonfmu 0.7 releases it once per instance


class {cls}(_adapter.ComponentSlave):
    """The {name} component as an FMI 2.0 co-simulation slave."""

    component = "{name}"
    components_package = _NAMES["components"]
'''


def wrapper_module(name: str) -> str:
    """The wrapper's module name (pythonfmu imports it by this name): ``quadfdi_<name>``."""
    return f"quadfdi_{name}"


def class_name(name: str) -> str:
    """The slave class name, also the FMU's model identifier: ``QuadfdiPlant``."""
    return "Quadfdi" + "".join(part.capitalize() for part in name.split("_"))


def wrapper_source(name: str, summary: str) -> str:
    """The wrapper module's text for component ``name``; ``summary`` is one line about it."""
    return _TEMPLATE.format(name=name, cls=class_name(name), summary=summary)
