"""Reading the project's input files (scenarios, sweep specs): the top-level mapping of a JSON
or YAML file, every problem an :class:`.errors.InputFileError` naming the file, where in it and
what is allowed, whatever the content (too large, not UTF-8, malformed, nested too deep, a
duplicate key, not a mapping)."""
from __future__ import annotations

import json
from pathlib import Path

from .errors import InputFileError

__all__ = ["MAX_FILE_BYTES", "MAX_DEPTH", "read_mapping"]

#: largest scenario or sweep-spec file read, bytes
MAX_FILE_BYTES = 16 * 2**20
#: deepest nesting of lists and mappings in a scenario or sweep spec
MAX_DEPTH = 64


def _no_duplicates(file: Path):
    def hook(pairs):
        out = {}
        for k, v in pairs:
            if k in out:
                raise InputFileError(file, k, v, f"each key once (also given as {out[k]!r})")
            out[k] = v
        return out
    return hook


def read_mapping(path: str | Path, kind: str = "scenario file") -> dict:
    """The top-level mapping of a JSON (.json) or YAML (.yaml/.yml) file; InputFileError if the
    file is missing, unreadable, too large, not UTF-8, malformed, nested too deep or not a
    mapping. ``kind`` names the file in messages."""
    file = Path(path)
    suffix = file.suffix.lower()
    if suffix not in (".json", ".yaml", ".yml"):
        raise InputFileError(file, "(file)", file.name, f"a .json, .yaml or .yml {kind}")
    try:
        size = file.stat().st_size
        if size > MAX_FILE_BYTES:
            raise InputFileError(file, "(file)", f"{size} bytes",
                                 f"a {kind} of at most {MAX_FILE_BYTES} bytes")
        text = file.read_bytes().decode("utf-8-sig")  # a byte-order mark is allowed
    except FileNotFoundError:
        raise InputFileError(file, "(file)", str(file), f"an existing {kind}") from None
    except IsADirectoryError:
        raise InputFileError(file, "(file)", str(file), f"a {kind}, not a folder") from None
    except UnicodeDecodeError as e:
        raise InputFileError(file, "(encoding)", f"byte {e.start}",
                             f"a UTF-8 text file ({e.reason})") from None
    except OSError as e:
        raise InputFileError(file, "(file)", str(file), f"a readable {kind} ({e})") from None
    try:
        if suffix == ".json":
            try:
                data = json.loads(text, object_pairs_hook=_no_duplicates(file))
            except json.JSONDecodeError as e:
                raise InputFileError(file, "(syntax)", f"line {e.lineno}, column {e.colno}",
                                     f"valid JSON ({e.msg})") from None
        else:
            import yaml

            try:
                data = yaml.safe_load(text)
            except yaml.YAMLError as e:
                mark = getattr(e, "problem_mark", None)
                where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "?"
                raise InputFileError(file, "(syntax)", where,
                                     f"valid YAML ({getattr(e, 'problem', None) or e})") from None
    except RecursionError:
        raise InputFileError(file, "(structure)", "nested too deep to read",
                             f"lists and mappings nested at most {MAX_DEPTH} levels") from None
    if _depth(data) > MAX_DEPTH:
        raise InputFileError(file, "(structure)", f"nested more than {MAX_DEPTH} levels",
                             f"lists and mappings nested at most {MAX_DEPTH} levels")
    if not isinstance(data, dict):
        raise InputFileError(file, "(top level)", type(data).__name__, "a mapping of keys")
    return data


def _depth(value, limit: int = MAX_DEPTH + 1) -> int:
    """How deep lists and mappings nest in ``value`` (a scalar 0, ``{}`` 1; counting stops past
    ``limit``)."""
    depth, level = 0, [value]
    while depth <= limit:
        containers = [v for v in level if isinstance(v, (dict, list))]
        if not containers:
            break
        depth += 1
        level = [x for c in containers for x in (c.values() if isinstance(c, dict) else c)]
    return depth
