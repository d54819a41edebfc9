"""Read an SSP 1.0 system structure description (``SystemStructure.ssd``) into a small model.

Supported: one flat system of FMU components (``ssd:Component``) with typed connectors
(``ssc:Real`` with a unit declared in ``ssd:Units``, ``ssc:Integer``, ``ssc:Boolean``,
``ssc:String``, ``ssc:Enumeration``; ``ssc:Binary`` is refused), connections
from an output (``startElement``/``startConnector``) to an input (``endElement``/``endConnector``;
libcosim reads them in that order), parameter bindings (``ssd:ParameterBindings`` /
``ssd:ParameterBinding`` with a ``source`` .ssv file relative to the SSD, or an inline
``ssd:ParameterValues``; read by :mod:`.ssv`, kept on each :class:`Element` in binding order), and
``ssd:DefaultExperiment`` with the OSP step-size annotation
``<osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="..."/></osp:Algorithm>`` (a bare
``osp:FixedStepAlgorithm`` is accepted too), and per component the step size libcosim reads,
``<ssd:Annotations><ssc:Annotation type="com.opensimulationplatform"><osp:StepSizeHint
value="0.01"/></ssc:Annotation></ssd:Annotations>`` (:attr:`Element.step_size`: the component
steps at that multiple of the base step, see :mod:`..master`). Nested systems, signal
dictionaries, parameter mappings, binding prefixes and connection transformations are refused
with an :class:`InputFileError` rather than ignored. Documents with a DOCTYPE (and so any entity
declaration) are refused before use; the parser never resolves entities nor touches the network.

An ``.ssp`` archive is extracted safely (:func:`.archive.open_ssp`) into a temporary folder that
lives as long as the returned :class:`SystemStructure` (its ``root``); messages about a file in
the archive name it as ``archive.ssp!/member``.
"""
from __future__ import annotations

import shutil
import weakref
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any, NamedTuple
from urllib.parse import unquote, urlsplit

from lxml import etree

from ..errors import InputFileError
from .archive import open_ssp
from .ssv import PARAMETER_SET_TYPE, ParameterSet, load_ssv, parse_parameter_set
from .xmlread import OSP, SSC, SSD, parse_units, read_xml, where

__all__ = [
    "SSD_FILE",
    "Connector",
    "ParameterBinding",
    "Element",
    "Connection",
    "DefaultExperiment",
    "SystemStructure",
    "locate_ssd",
    "load_ssd",
    "relative_source",
]

SSD_FILE = "SystemStructure.ssd"
_SSD, _SSC, _OSP = SSD, SSC, OSP
_KINDS = ("input", "output", "parameter", "calculatedParameter", "inout")
_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
_FMU_TYPE = "application/x-fmu-sharedlibrary"


@dataclass(frozen=True)
class Connector:
    """One connector: name (the variable's FMI name), kind, type (an FMI 2.0 type: 'Real',
    'Integer', 'Boolean', 'String', 'Enumeration'), unit ('' for none)."""

    name: str
    kind: str
    type: str
    unit: str = ""


@dataclass(frozen=True)
class ParameterBinding:
    """One ssd:ParameterBinding: its ``source`` as written in the SSD ('' for inline values),
    the parsed parameter set and the binding's line in the SSD."""

    source: str
    parameter_set: ParameterSet
    line: int | None = None


@dataclass(frozen=True)
class Element:
    """One component: its name in the system, its source URI, its connectors, its parameter
    bindings (in SSD order: a later binding wins) and its own step size (s; None: the base
    step) with the SSD line that declares it."""

    name: str
    source: str
    connectors: tuple[Connector, ...]
    _by_name: dict = field(default_factory=dict, compare=False, repr=False)
    bindings: tuple[ParameterBinding, ...] = ()
    step_size: float | None = None
    step_size_line: int | None = field(default=None, compare=False)

    def __post_init__(self):
        self._by_name.update((c.name, c) for c in self.connectors)

    @property
    def stem(self) -> str:
        """The source file's stem: ``resources/plant.fmu`` -> ``plant``."""
        return PurePosixPath(self.source).stem

    def connector(self, name: str) -> Connector | None:
        return self._by_name.get(name)

    @property
    def parameter_sets(self) -> tuple[ParameterSet, ...]:
        return tuple(b.parameter_set for b in self.bindings)

    def start_values(self) -> dict[str, Any]:
        """``{fmi_name: value}`` of every binding, a later binding winning: what an FMU slave
        sets before initialization (unchecked here; :func:`.ssv.apply_parameter_sets` checks)."""
        out: dict[str, Any] = {}
        for b in self.bindings:
            out.update(b.parameter_set.values())
        return out


class Connection(NamedTuple):
    """Data flows from ``start_element.start_connector`` (an output) to the end (an input)."""

    start_element: str
    start_connector: str
    end_element: str
    end_connector: str


@dataclass(frozen=True)
class DefaultExperiment:
    """Start and stop time, s, and the fixed base step, s (None where the SSD gives none)."""

    start: float = 0.0
    stop: float | None = None
    step_size: float | None = None


@dataclass(frozen=True)
class SystemStructure:
    """A parsed SSD: where it came from (``file``: the .ssd, or the .ssp archive), its elements,
    connections, units and experiment. ``root`` is the folder the SSD's relative URIs
    (``resources/plant.fmu``, ``airframe.ssv``) resolve against: the SSD's folder, or for an
    archive the folder it was extracted into (``archive``), removed with this object."""

    file: Path
    name: str
    elements: tuple[Element, ...]
    connections: tuple[Connection, ...]
    units: dict = field(default_factory=dict)  # unit name -> {base unit exponent: int, factor, offset}
    experiment: DefaultExperiment = DefaultExperiment()
    root: Path | None = None
    archive: Path | None = None

    @property
    def ssd_path(self) -> Path:
        """The SSD file itself (inside ``root`` for an archive)."""
        return self.root / SSD_FILE if self.archive is not None else self.file

    def element(self, name: str) -> Element | None:
        for e in self.elements:
            if e.name == name:
                return e
        return None


def locate_ssd(path: str | Path) -> Path:
    """The SSD file or .ssp archive behind ``path`` (a folder holding SystemStructure.ssd, an .ssd
    file, or an .ssp archive); InputFileError when there is none."""
    p = Path(path)
    if p.is_dir():
        q = p / SSD_FILE
        if q.is_file():
            return q
        raise InputFileError(p, "(folder)", str(p), f"a folder holding {SSD_FILE}")
    if p.is_file() and p.suffix.lower() in (".ssd", ".ssp"):
        return p
    raise InputFileError(p, "(file)", str(p),
                         f"an existing folder holding {SSD_FILE}, an .ssd file or an .ssp archive")


def _float(file: Path, el: etree._Element, attr: str, default: float | None) -> float | None:
    text = el.get(attr)
    if text is None:
        return default
    try:
        return float(text)
    except ValueError:
        raise InputFileError(file, where(el, attr), text, "a number") from None


def load_ssd(path: str | Path) -> SystemStructure:
    """Parse and check the SSD behind ``path`` (see :func:`locate_ssd`).

    Checks: unique element and connector names, known connector kinds and types, declared units,
    connections whose ends exist and go from an output to an input of the same type and unit, at
    most one connection into each input. Every problem is an :class:`InputFileError` naming the
    file, the element (with its line), the value found and what is allowed.
    """
    found = locate_ssd(path)
    if found.suffix.lower() != ".ssp":
        return _load(found, found, found.parent, None)
    folder = open_ssp(found)
    try:
        if not (folder / SSD_FILE).is_file():
            raise InputFileError(found, "(archive)", str(found),
                                 f"an .ssp archive holding {SSD_FILE} at its top level")
        system = _load(found, f"{found}!/{SSD_FILE}", folder, found)
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    weakref.finalize(system, shutil.rmtree, str(folder), True)
    return system


def _load(found: Path, file: Any, folder: Path, archive: Path | None) -> SystemStructure:
    """Parse the SSD at ``folder`` (``found`` itself when it is an .ssd); ``file`` names it in
    messages."""
    ssd = found if archive is None else folder / SSD_FILE
    root = read_xml(file, ssd, "a system structure")
    if root.tag != _SSD + "SystemStructureDescription":
        raise InputFileError(file, "root element", etree.QName(root).text,
                             "ssd:SystemStructureDescription of SSP 1.0")
    version = root.get("version", "")
    if not version.startswith("1."):
        raise InputFileError(file, where(root, "version"), version, "1.x (SSP 1.0)")
    units = parse_units(file, root.find(_SSD + "Units"))
    system = root.find(_SSD + "System")
    if system is None:
        raise InputFileError(file, where(root), "no ssd:System", "exactly one ssd:System")

    def member(rel: str) -> str:
        return f"{archive}!/{rel}" if archive is not None else str(folder / rel)

    elements = _elements(file, system, units, folder, member)
    connections = _connections(file, system, {e.name: e for e in elements})
    return SystemStructure(file=found, name=system.get("name", root.get("name", "")),
                           elements=tuple(elements), connections=tuple(connections),
                           units=units, experiment=_experiment(file, root), root=folder,
                           archive=archive)


def _elements(file: Any, system: etree._Element, units: dict, folder: Path,
              member) -> list[Element]:
    out: list[Element] = []
    seen: set[str] = set()
    block = system.find(_SSD + "Elements")
    if block is None:
        return out
    for el in block:
        tag = etree.QName(el).localname
        if el.tag != _SSD + "Component":
            raise InputFileError(file, where(el), f"ssd:{tag}",
                                 "ssd:Component (nested systems and signal dictionaries are "
                                 "not supported)")
        name = el.get("name", "")
        if not name or name in seen:
            raise InputFileError(file, where(el, "name"), name, "a unique, non-empty name")
        seen.add(name)
        kind = el.get("type", _FMU_TYPE)
        if kind != _FMU_TYPE:
            raise InputFileError(file, where(el, "type"), kind, _FMU_TYPE)
        source = el.get("source")
        if not source:
            raise InputFileError(file, where(el, "source"), source, "a source URI such as "
                                 "resources/<name>.fmu")
        step, line = _step_size_hint(file, el)
        out.append(Element(name, source, tuple(_connectors(file, el, units)),
                           bindings=tuple(_bindings(file, el, units, folder, member)),
                           step_size=step, step_size_line=line))
    return out


def _step_size_hint(file: Any, comp: etree._Element) -> tuple[float | None, int | None]:
    """The component's ``osp:StepSizeHint`` value (s) and line, as libcosim's SSP parser reads
    it (the OSP annotation of the component); ``(None, None)`` without one."""
    block = comp.find(_SSD + "Annotations")
    if block is None:
        return None, None
    for ann in block.findall(_SSC + "Annotation"):
        if ann.get("type") != "com.opensimulationplatform":
            continue
        hint = ann.find(_OSP + "StepSizeHint")
        if hint is None:
            continue
        value = _float(file, hint, "value", None)
        if value is None or not (value > 0.0 and value < float("inf")):
            raise InputFileError(file, where(hint, "value"), hint.get("value"),
                                 "a step size > 0, s (a multiple of the base step)")
        return value, hint.sourceline
    return None, None


def relative_source(source: str) -> PurePosixPath | None:
    """The relative path a URI such as ``airframe.ssv`` or ``resources/plant.fmu`` names inside
    the system folder; None for an absolute path, a scheme (``http:``, ``file:``), a query or
    fragment, a backslash, or a path that leaves the folder (``..``)."""
    parts = urlsplit(source)
    if parts.scheme or parts.netloc or parts.query or parts.fragment:
        return None
    path = unquote(parts.path)
    if not path or "\\" in path or "\x00" in path:
        return None
    rel = PurePosixPath(path)
    if rel.is_absolute() or ".." in rel.parts or rel == PurePosixPath("."):
        return None
    return rel


def _bindings(file: Any, comp: etree._Element, units: dict, folder: Path,
              member) -> list[ParameterBinding]:
    block = comp.find(_SSD + "ParameterBindings")
    if block is None:
        return []
    owner = f"Component[{comp.get('name')}]"

    def at(el: etree._Element, what: str = "") -> str:
        return f"{owner}.{where(el, what)}"

    out: list[ParameterBinding] = []
    for b in block:
        if not isinstance(b.tag, str):
            continue
        if b.tag != _SSD + "ParameterBinding":
            raise InputFileError(file, at(b), etree.QName(b).text, "ssd:ParameterBinding")
        kind = b.get("type", PARAMETER_SET_TYPE)
        if kind != PARAMETER_SET_TYPE:
            raise InputFileError(file, at(b, "type"), kind, PARAMETER_SET_TYPE)
        if b.get("prefix", ""):
            raise InputFileError(file, at(b, "prefix"), b.get("prefix"),
                                 "no prefix (parameter names are the component's own)")
        if b.get("sourceBase", "SSD") != "SSD":
            raise InputFileError(file, at(b, "sourceBase"), b.get("sourceBase"),
                                 "SSD (sources relative to the SSD)")
        if b.find(_SSD + "ParameterMapping") is not None:
            raise InputFileError(file, at(b), "ssd:ParameterMapping",
                                 "none (parameter mappings are not supported)")
        inline = b.find(_SSD + "ParameterValues")
        source = b.get("source")
        if source is not None and inline is not None:
            raise InputFileError(file, at(b), "source and ssd:ParameterValues",
                                 "either a source or inline ssd:ParameterValues")
        if inline is not None:
            sets = [c for c in inline if isinstance(c.tag, str)]
            if len(sets) != 1:
                raise InputFileError(file, at(inline), f"{len(sets)} elements",
                                     "one inline ssv:ParameterSet")
            pset = parse_parameter_set(file, sets[0], units)
            out.append(ParameterBinding("", pset, b.sourceline))
            continue
        rel = relative_source(source or "")
        if rel is None:
            raise InputFileError(file, at(b, "source"), source,
                                 "a relative path to an .ssv file inside the system folder "
                                 "(no scheme, no absolute path, no '..')")
        path = folder / rel
        if not path.is_file():
            raise InputFileError(file, at(b, "source"), source,
                                 f"an existing .ssv file relative to the SSD (looked at "
                                 f"{member(rel.as_posix())})")
        pset = load_ssv(path, member(rel.as_posix()))
        out.append(ParameterBinding(source, pset, b.sourceline))
    return out


def _connectors(file: Any, comp: etree._Element, units: dict) -> list[Connector]:
    out: list[Connector] = []
    seen: set[str] = set()
    block = comp.find(_SSD + "Connectors")
    if block is None:
        return out
    for c in block.findall(_SSD + "Connector"):
        name = c.get("name", "")
        if not name or name in seen:
            raise InputFileError(file, where(c, "name"), name,
                                 f"a unique, non-empty connector name within {comp.get('name')}")
        seen.add(name)
        kind = c.get("kind", "")
        if kind not in _KINDS:
            raise InputFileError(file, where(c, "kind"), kind, " | ".join(_KINDS))
        typed = [t for t in c if isinstance(t.tag, str) and t.tag.startswith(_SSC)]
        if not typed:
            raise InputFileError(file, where(c), "no type",
                                 "a type element: " + ", ".join(f"ssc:{t}" for t in _TYPES))
        ctype = etree.QName(typed[0]).localname
        if ctype not in _TYPES:
            raise InputFileError(file, where(c), f"ssc:{ctype}",
                                 ", ".join(f"ssc:{t}" for t in _TYPES))
        unit = typed[0].get("unit", "") if ctype == "Real" else ""
        if unit and unit not in units:
            raise InputFileError(file, where(c, "unit"), unit,
                                 "a unit declared in ssd:Units: " + (", ".join(units) or "none"))
        out.append(Connector(name, kind, ctype, unit))
    return out


def _connections(file: Path, system: etree._Element,
                 elements: dict[str, Element]) -> list[Connection]:
    out: list[Connection] = []
    fed: dict[tuple[str, str], etree._Element] = {}
    block = system.find(_SSD + "Connections")
    if block is None:
        return out
    for c in block.findall(_SSD + "Connection"):
        ends = []
        for side, kind in (("start", "output"), ("end", "input")):
            ename = c.get(side + "Element")
            cname = c.get(side + "Connector", "")
            if ename is None:
                raise InputFileError(file, where(c, side + "Element"), None,
                                     "the name of a component (connections to the system's own "
                                     "connectors are not supported)")
            el = elements.get(ename)
            if el is None:
                raise InputFileError(file, where(c, side + "Element"), ename,
                                     "one of the components: " + ", ".join(elements))
            conn = el.connector(cname)
            if conn is None:
                raise InputFileError(file, where(c, side + "Connector"), f"{ename}.{cname}",
                                     f"a connector of {ename}")
            if conn.kind != kind:
                raise InputFileError(file, where(c, side + "Connector"),
                                     f"{ename}.{cname} (kind {conn.kind})",
                                     f"an {kind} at the {side} of a connection (data flow from "
                                     "startConnector to endConnector)")
            ends.append((ename, conn))
        (se, sc), (ee, ec) = ends
        if sc.type != ec.type:
            raise InputFileError(file, where(c), f"{se}.{sc.name} ({sc.type}) -> "
                                 f"{ee}.{ec.name} ({ec.type})", "connectors of the same type")
        if sc.unit != ec.unit:
            raise InputFileError(file, where(c), f"{se}.{sc.name} [{sc.unit}] -> "
                                 f"{ee}.{ec.name} [{ec.unit}]", "connectors of the same unit")
        if any(isinstance(t.tag, str) and t.tag.startswith(_SSC) for t in c):
            raise InputFileError(file, where(c), "a transformation",
                                 "none (connection transformations are not supported)")
        key = (ee, ec.name)
        if key in fed:
            raise InputFileError(file, where(c, "endConnector"), f"{ee}.{ec.name}",
                                 f"an input fed by one connection only (already fed at line "
                                 f"{fed[key].sourceline})")
        fed[key] = c
        out.append(Connection(se, sc.name, ee, ec.name))
    return out


def _experiment(file: Path, root: etree._Element) -> DefaultExperiment:
    ex = root.find(_SSD + "DefaultExperiment")
    if ex is None:
        return DefaultExperiment()
    start = _float(file, ex, "startTime", 0.0)
    stop = _float(file, ex, "stopTime", None)
    step = None
    for algo in ex.iter(_OSP + "FixedStepAlgorithm"):
        step = _float(file, algo, "baseStepSize", None)
        if step is None or not step > 0.0:
            raise InputFileError(file, where(algo, "baseStepSize"), algo.get("baseStepSize"),
                                 "a step size > 0, s")
        break
    if stop is not None and not stop > start:
        raise InputFileError(file, where(ex, "stopTime"), stop, f"greater than startTime {start:g}")
    return DefaultExperiment(start, stop, step)
