"""XML for the SSP readers: a parser that refuses DTDs and entities, element locations for
messages, and the ``Units`` block that ``.ssd`` and ``.ssv`` files share."""
from __future__ import annotations

from typing import Any

from lxml import etree

from ..errors import InputFileError

__all__ = ["SSD", "SSC", "SSV", "OSP", "SSD_NS", "SSC_NS", "SSV_NS", "OSP_NS", "MAX_XML_BYTES",
           "read_xml", "parse_xml", "where", "parse_units"]

#: largest .ssd or .ssv file read, bytes
MAX_XML_BYTES = 64 * 2**20

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
SSD, SSC, SSV, OSP = (f"{{{ns}}}" for ns in (SSD_NS, SSC_NS, SSV_NS, OSP_NS))


def read_xml(file: Any, path, document: str) -> etree._Element:
    """The root of the XML file at ``path`` (:func:`parse_xml`), refused with an
    InputFileError naming ``file`` when it is missing, unreadable or over
    :data:`MAX_XML_BYTES`."""
    from pathlib import Path

    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_XML_BYTES:
            raise InputFileError(file, "(file)", f"{size} bytes",
                                 f"{document} of at most {MAX_XML_BYTES} bytes")
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputFileError(file, "(file)", str(path), f"an existing file ({document})") \
            from None
    except OSError as e:
        raise InputFileError(file, "(file)", str(path), f"a readable file ({document}: {e})") \
            from None
    return parse_xml(file, data, document)


def parse_xml(file: Any, data: bytes, document: str = "a system structure") -> etree._Element:
    """The root of ``data``, parsed without DTDs, entities or network access; a document with a
    DOCTYPE is refused. ``document`` names the kind of file in the message."""
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False,
                             dtd_validation=False, huge_tree=False, remove_comments=True,
                             remove_pis=True)
    try:
        root = etree.fromstring(data, parser)
    except etree.XMLSyntaxError as e:
        raise InputFileError(file, "(syntax)", f"line {e.lineno}, column {e.offset}",
                             f"well-formed XML ({e.msg})") from None
    info = root.getroottree().docinfo
    if info.doctype or info.internalDTD is not None or info.externalDTD is not None:
        raise InputFileError(file, "DOCTYPE", info.doctype or "<!DOCTYPE ...>",
                             f"no DOCTYPE or entity declarations in {document}")
    return root


def where(el: etree._Element, what: str = "") -> str:
    """``Tag[name] (line n).attribute`` for messages."""
    tag = etree.QName(el).localname
    name = el.get("name")
    label = f"{tag}[{name}]" if name is not None else tag
    return f"{label} (line {el.sourceline}){'.' + what if what else ''}"


def parse_units(file: Any, block: etree._Element | None) -> dict:
    """``{name: {base unit: exponent, factor, offset}}`` of an ``ssd:Units`` / ``ssv:Units``
    block (None: no units declared)."""
    units: dict[str, dict] = {}
    if block is None:
        return units
    for u in block.findall(SSC + "Unit"):
        name = u.get("name", "")
        if not name or name in units:
            raise InputFileError(file, where(u, "name"), name, "a unit name declared once")
        base = u.find(SSC + "BaseUnit")
        exps: dict[str, float] = {}
        for k, v in (base.attrib.items() if base is not None else ()):
            try:
                exps[k] = float(v) if k in ("factor", "offset") else int(v)
            except ValueError:
                raise InputFileError(file, where(base, k), v, "a number") from None
        units[name] = exps
    return units
