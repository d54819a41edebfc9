"""SI base units of the unit strings the components use (``"N/(rad/s)2"`` -> kg m rad^-2).

FMI 2.0 ``UnitDefinitions`` and SSP ``ssc:BaseUnit`` both describe a unit by its exponents of the
SI base units (plus rad): :func:`base_units` reads the Modelica unit grammar the components'
metadata is written in and gives them.
"""
from __future__ import annotations

import functools
import re

from .errors import QuadfdiError

__all__ = ["BASE_UNITS", "base_units", "derived_unit", "UnitError"]

#: the base units, in the order FMI and SSP list their attributes
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
# unit symbol -> SI base-unit exponents (FMI 2.0 BaseUnit attributes)
_SYMBOLS: dict[str, dict[str, int]] = {
    "kg": {"kg": 1}, "m": {"m": 1}, "s": {"s": 1}, "A": {"A": 1}, "K": {"K": 1},
    "mol": {"mol": 1}, "cd": {"cd": 1}, "rad": {"rad": 1},
    "N": {"kg": 1, "m": 1, "s": -2}, "J": {"kg": 1, "m": 2, "s": -2},
    "W": {"kg": 1, "m": 2, "s": -3}, "Pa": {"kg": 1, "m": -1, "s": -2}, "Hz": {"s": -1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
}
_TOKEN = re.compile(r"\s*([A-Za-z]+|\d+|[().\/])")


class UnitError(QuadfdiError, ValueError):
    """A unit string this module cannot read; the message names it and what is allowed."""


def base_units(unit: str) -> dict[str, int]:
    """SI base-unit exponents of ``unit``, e.g. ``"N/(rad/s)2"`` -> ``{kg: 1, m: 1, rad: -2}``.

    Grammar (Modelica's, with exponents also after parentheses): factors joined by ``.``, at most
    one ``/`` followed by a single factor; a factor is a symbol, ``1`` or a parenthesized unit,
    optionally followed by an integer exponent.
    """
    return dict(_parsed(unit))


@functools.lru_cache(maxsize=512)
def _parsed(unit: str) -> tuple[tuple[str, int], ...]:
    """:func:`base_units` as items, read once per unit string (the detector's gain units read
    the same dozen strings 1296 times at its import)."""
    tokens = _tokens(unit)
    pos, dims = _expression(unit, tokens, 0)
    if pos != len(tokens):
        raise UnitError(f"unit {unit!r}: unexpected {tokens[pos]!r}")
    return tuple((k, v) for k, v in dims.items() if v)


@functools.lru_cache(maxsize=512)
def derived_unit(*factors: tuple[str, int]) -> str:
    """The unit of a product of powers of units, written in base units: ``derived_unit(("m/s",
    1), ("s", -1), ("rad", -1))`` -> ``"m/(s2.rad)"``; ``"1"`` for a dimensionless result.

    For quantities whose unit follows from others, e.g. a gain from state j to the derivative of
    state i, (unit of x_i) / (s (unit of x_j)).
    """
    dims: dict[str, int] = {}
    for unit, power in factors:
        dims = _add(dims, base_units(unit), power)
    up = [k + (str(dims[k]) if dims[k] > 1 else "") for k in BASE_UNITS if dims.get(k, 0) > 0]
    down = [k + (str(-dims[k]) if dims[k] < -1 else "") for k in BASE_UNITS
            if dims.get(k, 0) < 0]
    text = ".".join(up) or "1"
    if down:
        text += "/" + (down[0] if len(down) == 1 else "(" + ".".join(down) + ")")
    return text


def _tokens(unit: str) -> list[str]:
    out, pos = [], 0
    text = unit.rstrip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if not m:
            raise UnitError(f"unit {unit!r}: cannot read {text[pos:]!r}")
        out.append(m.group(1))
        pos = m.end()
    return out


def _expression(unit, tokens, pos):
    pos, dims = _product(unit, tokens, pos)
    if pos < len(tokens) and tokens[pos] == "/":
        pos, den = _factor(unit, tokens, pos + 1)
        dims = _add(dims, den, -1)
    return pos, dims


def _product(unit, tokens, pos):
    pos, dims = _factor(unit, tokens, pos)
    while pos < len(tokens) and tokens[pos] == ".":
        pos, more = _factor(unit, tokens, pos + 1)
        dims = _add(dims, more, 1)
    return pos, dims


def _factor(unit, tokens, pos):
    if pos >= len(tokens):
        raise UnitError(f"unit {unit!r}: ends where a factor is expected")
    tok = tokens[pos]
    if tok == "(":
        pos, dims = _expression(unit, tokens, pos + 1)
        if pos >= len(tokens) or tokens[pos] != ")":
            raise UnitError(f"unit {unit!r}: unbalanced parenthesis")
        pos += 1
    elif tok == "1":
        return pos + 1, {}
    elif tok in _SYMBOLS:
        dims = dict(_SYMBOLS[tok])
        pos += 1
    else:
        raise UnitError(f"unit {unit!r}: unknown symbol {tok!r}; known: "
                        f"{', '.join(sorted(_SYMBOLS))} and 1")
    if pos < len(tokens) and tokens[pos].isdigit():
        dims = _add({}, dims, int(tokens[pos]))
        pos += 1
    return pos, dims


def _add(a: dict, b: dict, k: int) -> dict:
    out = dict(a)
    for key, v in b.items():
        out[key] = out.get(key, 0) + k * v
    return out
