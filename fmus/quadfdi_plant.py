"""FMU wrapper of the quadrotor plant (``components/plant.py``).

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


class QuadfdiPlant(_support.ComponentSlave):
    """The plant; the loss of effectiveness ``alpha[i]`` must lie in [0, 1]."""

    component = "plant"
    components_package = _NAMES["components"]
