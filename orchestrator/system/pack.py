"""Pack a system and its FMUs into one SSP archive (``.ssp``) for other tool chains.

    quadfdi ssp [--ssd-dir ssp] [--fmu-dir build/fmus] [--out build/quadfdi.ssp]
                [--allow-missing-fmus] [--step-size COMPONENT=SECONDS ...]

:func:`pack_ssp` writes ``SystemStructure.ssd``, every ``.ssv`` the SSD binds, and
``resources/<name>.fmu`` for each component (the SSD's ``source``, taken from ``fmu_dir``) into a
zip with fixed timestamps and permissions, so the same inputs give the same bytes. A missing FMU
is an error naming it unless ``allow_missing_fmus``. ``step_sizes`` (``--step-size
trajectory=0.01``) writes per-component step sizes into the archive's SSD (the OSP
``osp:StepSizeHint`` annotation that libcosim and our master read: that component steps every n
base steps; :mod:`.stepsizes`).
"""
from __future__ import annotations

import os
import stat
import zipfile
from pathlib import Path
from typing import Mapping

from ..errors import InputFileError
from ..paths import SYSTEM_DIR
from .ssd import SSD_FILE, load_ssd, relative_source
from .stepsizes import step_size_argument, with_step_sizes

__all__ = ["pack_ssp", "create_command_parser", "command"]

_DATE = (1980, 1, 1, 0, 0, 0)  # the earliest zip timestamp: reproducible archives


def pack_ssp(ssd_dir: str | Path = SYSTEM_DIR, fmu_dir: str | Path = "build/fmus",
             out: str | Path = "build/quadfdi.ssp", *, allow_missing_fmus: bool = False,
             step_sizes: Mapping[str, float | None] | None = None) -> Path:
    """Write the SSP archive ``out`` from the system at ``ssd_dir`` (checked with
    :func:`.ssd.load_ssd`) and the FMUs in ``fmu_dir`` (``<fmu_dir>/<name>.fmu`` for the
    source ``resources/<name>.fmu``); returns ``out``. A missing FMU is an
    :class:`InputFileError` unless ``allow_missing_fmus`` (then it is left out)."""
    system = load_ssd(ssd_dir)
    entries: dict[str, Path | bytes] = {
        SSD_FILE: with_step_sizes(system.ssd_path, step_sizes) if step_sizes else system.ssd_path}
    for el in system.elements:
        for b in el.bindings:
            if b.source:  # a source inside the folder: load_ssd checked it
                rel = relative_source(b.source).as_posix()
                entries.setdefault(rel, system.root / rel)
    fmu_dir = Path(fmu_dir)
    for el in system.elements:
        rel = relative_source(el.source)
        if rel is None:
            raise InputFileError(system.file, f"Component[{el.name}].source", el.source,
                                 "a relative path inside the archive, e.g. resources/<name>.fmu")
        fmu = fmu_dir / rel.name
        if not fmu.is_file():
            if allow_missing_fmus:
                continue
            raise InputFileError(fmu, f"Component[{el.name}].source", el.source,
                                 f"an FMU built at {fmu} (make fmus), or allow missing FMUs "
                                 "(--allow-missing-fmus)")
        entries[rel.as_posix()] = fmu
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(f".{out.name}.partial")
    try:
        with zipfile.ZipFile(partial, "w") as z:
            for name, src in entries.items():
                info = zipfile.ZipInfo(name, date_time=_DATE)
                info.external_attr = (stat.S_IFREG | 0o644) << 16
                info.create_system = 3  # unix, so the mode above is read as one
                info.compress_type = zipfile.ZIP_STORED if name.endswith(".fmu") \
                    else zipfile.ZIP_DEFLATED
                z.writestr(info, src if isinstance(src, bytes) else src.read_bytes())
        os.replace(partial, out)
    finally:
        partial.unlink(missing_ok=True)
    return out


def create_command_parser(parser) -> None:
    """``quadfdi ssp``: the options map onto :func:`pack_ssp`."""
    parser.add_argument("--ssd-dir", default=SYSTEM_DIR,
                        help="system folder (default: the project's ssp/)")
    parser.add_argument("--fmu-dir", default="build/fmus",
                        help="folder of the built FMUs (default: %(default)s)")
    parser.add_argument("--out", default="build/quadfdi.ssp",
                        help="archive to write (default: %(default)s)")
    parser.add_argument("--allow-missing-fmus", action="store_true",
                        help="leave out FMUs that are not built instead of failing")
    parser.add_argument("--step-size", action="append", default=[], type=step_size_argument,
                        metavar="COMPONENT=SECONDS",
                        help="that component steps at this multiple of the base step (the "
                             "SSD's osp:StepSizeHint, read by libcosim and our master); repeat "
                             "for several, e.g. --step-size trajectory=0.01 --step-size "
                             "wind=0.01")
    parser.set_defaults(command=command)


def command(args) -> int:
    """0 written; a bad or missing input raises (the CLI prints one line, exit 2)."""
    print(pack_ssp(args.ssd_dir, args.fmu_dir, args.out,
                   allow_missing_fmus=args.allow_missing_fmus,
                   step_sizes=dict(args.step_size) or None))
    return 0
