"""Per-component step sizes in an SSD: the OSP annotation libcosim reads,

    <ssd:Component name="trajectory" ...>
      ...
      <ssd:Annotations>
        <ssc:Annotation type="com.opensimulationplatform">
          <osp:StepSizeHint value="0.01"/>
        </ssc:Annotation>
      </ssd:Annotations>
    </ssd:Component>

:func:`multirate_factors` turns the hints of a loaded system into whole numbers of base steps (and
refuses one that is not); :func:`with_step_sizes` writes (or replaces, or with ``None`` removes) it
for named components and returns the new document; :func:`write_system` copies a system folder
(the SSD and every file it binds) with such step sizes into another folder. Our master and
libcosim then step that component every n base steps (:mod:`..master`); ``quadfdi ssp
--step-size trajectory=0.01`` packs such a system into an archive.
"""
from __future__ import annotations

import shutil
from pathlib import Path
from typing import Mapping

from lxml import etree

from ..errors import InputFileError
from .ssd import SSD_FILE, SystemStructure, load_ssd, locate_ssd, relative_source
from .xmlread import OSP, OSP_NS, SSC, SSD

__all__ = ["multirate_factors", "parse_step_size", "step_size_argument", "with_step_sizes",
           "write_system"]

_OSP_TYPE = "com.opensimulationplatform"


def multirate_factors(system: SystemStructure, step: float) -> dict[str, int]:
    """``{element: n}`` for each element whose ``osp:StepSizeHint`` is n > 1 base steps (n = 1 is
    left out); InputFileError for a step size that is not a whole multiple of ``step`` (libcosim
    would round it down with a warning; we refuse rather than run another system)."""
    base_ns = round(step * 1e9)
    out = {}
    for el in system.elements:
        if el.step_size is None:
            continue
        own_ns = round(el.step_size * 1e9)
        n, rest = divmod(own_ns, base_ns)
        if n < 1 or rest:
            line = f" (line {el.step_size_line})" if el.step_size_line else ""
            raise InputFileError(system.file, f"{el.name}: osp:StepSizeHint value{line}",
                                 el.step_size, f"a whole multiple of the base step {step:g} s")
        if n > 1:
            out[el.name] = n
    return out


def parse_step_size(text: str) -> tuple[str, float]:
    """``"trajectory=0.01"`` -> ``("trajectory", 0.01)``; ValueError naming what is allowed."""
    name, eq, value = text.partition("=")
    try:
        seconds = float(value)
    except ValueError:
        seconds = float("nan")
    if not eq or not name or not (0.0 < seconds < float("inf")):
        raise ValueError(f"--step-size {text!r} is not allowed: COMPONENT=SECONDS with a step "
                         "> 0, e.g. trajectory=0.01")
    return name, seconds


def step_size_argument(text: str) -> tuple[str, float]:
    """:func:`parse_step_size` as an argparse ``type`` (a bad value: argparse's own one-line
    refusal, exit 2)."""
    import argparse

    try:
        return parse_step_size(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def with_step_sizes(ssd: str | Path, step_sizes: Mapping[str, float | None]) -> bytes:
    """The SSD at ``ssd`` (a file or a system folder) with each named component's
    ``osp:StepSizeHint`` set to its value in s (``None``: removed). An unknown name is an
    :class:`InputFileError` listing the components."""
    system = load_ssd(ssd)  # checked as any system is
    path = system.ssd_path
    tree = etree.parse(str(path), etree.XMLParser(resolve_entities=False, no_network=True,
                                                  remove_blank_text=False))
    comps = {c.get("name"): c for c in tree.getroot().iter(SSD + "Component")}
    for name, seconds in step_sizes.items():
        comp = comps.get(name)
        if comp is None:
            raise InputFileError(path, "--step-size", name,
                                 f"a component of the system: {', '.join(comps)}")
        _set_hint(comp, seconds)
    return etree.tostring(tree, xml_declaration=True, encoding="UTF-8")


def _set_hint(comp: etree._Element, seconds: float | None) -> None:
    block = comp.find(SSD + "Annotations")
    if block is not None:  # drop an old hint (and an OSP annotation left empty)
        for ann in block.findall(SSC + "Annotation"):
            if ann.get("type") == _OSP_TYPE:
                for hint in ann.findall(OSP + "StepSizeHint"):
                    ann.remove(hint)
                if len(ann) == 0:
                    block.remove(ann)
        if len(block) == 0:
            comp.remove(block)
            block = None
    if seconds is None:
        return
    if block is None:
        block = etree.SubElement(comp, SSD + "Annotations")
    ann = etree.SubElement(block, SSC + "Annotation", type=_OSP_TYPE)
    etree.SubElement(ann, OSP + "StepSizeHint", nsmap={"osp": OSP_NS}, value=repr(float(seconds)))


def write_system(src: str | Path, dest: str | Path,
                 step_sizes: Mapping[str, float | None]) -> Path:
    """Copy the system folder ``src`` (its SSD and every parameter set it binds, plus the other
    ``.ssv`` files next to it) to ``dest`` with ``step_sizes`` written into the SSD; returns the
    new SSD's path. FMU sources are not copied (``resources/`` is looked up as for any system)."""
    found = locate_ssd(src)
    if found.suffix.lower() == ".ssp":
        raise InputFileError(found, "(system)", str(found), "a system folder or an .ssd file")
    system = load_ssd(found)
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    for ssv in found.parent.glob("*.ssv"):
        shutil.copyfile(ssv, dest / ssv.name)
    for el in system.elements:
        for b in el.bindings:
            rel = relative_source(b.source) if b.source else None
            if rel is not None and not (dest / rel).is_file():
                (dest / rel).parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(found.parent / rel, dest / rel)
    out = dest / SSD_FILE
    out.write_bytes(with_step_sizes(found, step_sizes))
    return out
