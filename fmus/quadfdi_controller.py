"""FMU wrapper of the sliding-mode controller (``components/controller.py``).

Importable only from an FMU's ``resources/`` (``fmus/build.py`` puts ``quadfdi_fmu.json`` beside
it, naming this FMU's own copies of the support module and of ``components/``).
"""
import importlib
import json
from pathlib import Path

# pythonfmu runs this file again in this namespace for every new instance (its findClass):
# the names of the first import stay, as does the class that uses them
_NAMES = globals().get("_NAMES") or json.loads(
    Path(__file__).with_name("quadfdi_fmu.json").read_text())
_support = importlib.import_module(_NAMES["support"])
_support.hold_namespace(globals())  # pythonfmu 0.7 releases it once per instance


class QuadfdiController(_support.ComponentSlave):
    """The sliding-mode controller as an FMI 2.0 co-simulation slave."""

    component = "controller"
    components_package = _NAMES["components"]
