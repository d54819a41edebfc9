"""Sweep specs: read and check a spec, and expand it into its cases.

A sweep spec (JSON, or YAML for .yaml/.yml) names a base scenario and the factors to vary::

    {"description": "Rotor losses with gusts",
     "base": "../scenarios/square_nominal.json",
     "seed": 2020,
     "end": 20.0,
     "fixed": {"gust.duration": 0.5},
     "grid": {"fault.rotor": [1, 2, 3, 4], "fault.loe": {"linspace": [0.1, 1.0, 10]}},
     "random": {"n": 2, "factors": {"fault.time": {"uniform": [2.0, 12.0]},
                                     "gust.time": {"uniform": [1.0, 14.0]},
                                     "gust.direction": {"uniform": [0, 360]}}}}

Keys (``base`` required):

``description``  free text.
``base``         the base scenario file, relative to the spec.
``seed``         integer >= 0 (default 0): every case's scenario seed and random draws derive
                 from it and the case index, so the same spec gives the same cases.
``end``          stop time of every case, s (default: the base scenario's).
``grid``         ``{factor: values}``: the full factorial product, factors in the spec's order,
                 the last one varying fastest. ``values`` is a non-empty list of numbers or
                 ``{"linspace": [first, last, count]}``.
``random``       ``{"n": samples per grid point, "paired": false, "factors": {factor: dist}}`` with
                 ``dist`` one of ``{"uniform": [lo, hi]}``, ``{"normal": [mean, sd]}``,
                 ``{"integers": [lo, hi]}`` (both included) or ``{"choice": [v, ...]}``. Draws come
                 from a generator seeded by (seed, case index); with ``paired`` by (seed, block,
                 sample index), so every grid point sees the same draws (common random numbers,
                 e.g. to compare detector thresholds on the same gusts).
``fixed``        ``{factor: value}`` for every case.
``blocks``       instead of a top-level ``grid``: a list of ``{name, grid, random, fixed}``, each
                 expanded like a spec of its own (its cases follow the previous block's); the
                 top-level ``random`` and ``fixed`` are defaults that a block's own entries extend.

Factors: :mod:`.synthesis`. Every problem is an :class:`InputFileError` naming the spec file,
the field, the value and what is allowed.
"""
from __future__ import annotations

import itertools
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputFileError
from .synthesis import (FAULT_FACTORS, GUST_FACTORS, SPECIAL_FACTORS, Case, CaseBuilder, draw,
                        finite)

__all__ = ["Spec", "load_spec"]

_TOP_KEYS = ("description", "base", "seed", "end", "grid", "random", "fixed", "blocks")
_BLOCK_KEYS = ("name", "grid", "random", "fixed")
_RANDOM_KEYS = ("n", "paired", "factors")
_DISTS = {"uniform": 2, "normal": 2, "integers": 2, "choice": None}
_SPECIAL = SPECIAL_FACTORS


@dataclass(frozen=True)
class Spec:
    """A checked sweep spec and its cases, in index order."""

    file: Path
    description: str
    base: Path
    seed: int
    cases: tuple[Case, ...]
    factor_names: tuple[str, ...]  # the factor columns: fault.*, gust.*, then parameters


def load_spec(path: str | Path) -> Spec:
    """Read and check a sweep spec and generate its cases; every problem is an
    :class:`InputFileError` naming the spec file, the field, the value and what is allowed."""
    from ..scenario import load_scenario, read_mapping

    file = Path(path)
    if file.suffix.lower() not in (".json", ".yaml", ".yml"):
        raise InputFileError(file, "(file)", file.name, "a .json, .yaml or .yml sweep spec")
    if not file.is_file():
        raise InputFileError(file, "(file)", str(file), "an existing sweep spec file")
    data = read_mapping(file, "sweep spec")
    for key in data:
        if key not in _TOP_KEYS:
            raise InputFileError(file, str(key), data[key],
                                 "one of the keys " + ", ".join(_TOP_KEYS))
    description = data.get("description", "")
    if not isinstance(description, str):
        raise InputFileError(file, "description", description, "a string")
    seed = data.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise InputFileError(file, "seed", seed, "an integer >= 0")
    base_rel = data.get("base")
    if not isinstance(base_rel, str) or not base_rel:
        raise InputFileError(file, "base", base_rel,
                             "the path of the base scenario file, relative to the spec")
    base = (file.parent / base_rel).resolve()
    if not base.is_file():
        raise InputFileError(file, "base", base_rel,
                             f"an existing scenario file relative to the spec (looked at {base})")
    base_scenario = load_scenario(base)  # its own problems name the base file
    base_data = read_mapping(base)
    step = base_scenario.step_size
    end = data.get("end", base_scenario.end)
    if not finite(end) or end <= 0:
        raise InputFileError(file, "end", end, "a finite number > 0, s")
    n_steps = round(end / step)
    if n_steps < 1 or abs(n_steps * step - end) > 1e-9 * end:
        raise InputFileError(file, "end", end, f"a multiple of the base's stepSize = {step:g} s")
    end = float(end)

    blocks = _blocks(file, data)
    checker = CaseBuilder(file, base_scenario, end, step)
    cases: list[Case] = []
    names: list[str] = list(FAULT_FACTORS)
    for b_index, (bname, where, grid, rnd, fixed) in enumerate(blocks):
        for fname, fwhere in itertools.chain(((n, f"{where}grid") for n in grid),
                                             ((n, f"{where}random.factors")
                                              for n in rnd["factors"]),
                                             ((n, f"{where}fixed") for n in fixed)):
            checker.name(fname, f"{fwhere}[{fname!r}]")
            if fname not in names:
                names.append(fname)
        given = set(grid) | set(rnd["factors"]) | set(fixed)
        if given & set(FAULT_FACTORS) and not set(FAULT_FACTORS) <= given:
            missing = ", ".join(n for n in FAULT_FACTORS if n not in given)
            raise InputFileError(file, where.rstrip('.') or '(top level)', ", ".join(
                sorted(given & set(FAULT_FACTORS))), f"fault.rotor, fault.time and fault.loe "
                f"together (missing {missing})")
        if given & set(GUST_FACTORS) and not {"gust.time", "gust.duration"} <= given:
            missing = ", ".join(n for n in ("gust.time", "gust.duration") if n not in given)
            raise InputFileError(file, where.rstrip('.') or '(top level)', ", ".join(
                sorted(given & set(GUST_FACTORS))), f"gust.time and gust.duration with any "
                f"gust factor (missing {missing})")
        if given & set(GUST_FACTORS):
            names.extend(n for n in GUST_FACTORS if n not in names)
        points = list(itertools.product(*grid.values())) if grid else [()]
        for point in points:
            for j in range(rnd["n"]):
                index = len(cases)
                values: dict[str, Any] = dict(zip(grid, point))
                if rnd["factors"]:
                    key = [seed, b_index, j, 2] if rnd["paired"] else [seed, index, 1]
                    rng = np.random.default_rng(np.random.SeedSequence(key))
                    for fname, (dist, args) in rnd["factors"].items():
                        values[fname] = draw(rng, dist, args)
                values.update(fixed)
                ordered = {n: values[n] for n in itertools.chain(grid, rnd["factors"], fixed)}
                cases.append(checker.case(index, bname, seed, ordered, base_data, where, grid,
                                          rnd, fixed))
    if not cases:
        raise InputFileError(file, "grid", data.get("grid"), "at least one case")
    width = max(4, len(str(len(cases) - 1)))
    cases = [Case(f"c{c.index:0{width}d}", c.index, c.block, c.seed, c.factors, c.scenario)
             for c in cases]
    _check_first(file, cases[0])
    used = {n for c in cases for n in c.factors}
    present = [*FAULT_FACTORS, *(n for n in GUST_FACTORS if n in used),
               *(n for n in names if n not in _SPECIAL and n in used)]
    return Spec(file=file, description=description, base=base, seed=seed, cases=tuple(cases),
                factor_names=tuple(present))


def _blocks(file: Path, data: dict) -> list[tuple[str, str, dict, dict, dict]]:
    """(name, field prefix, grid, random, fixed) of each block, checked and expanded."""
    top_random = data.get("random")
    top_fixed = data.get("fixed", {})
    if "blocks" not in data:
        grid = _grid(file, data.get("grid", {}), "grid")
        rnd = _random(file, top_random, "random")
        fixed = _fixed(file, top_fixed, "fixed")
        _disjoint(file, "", grid, rnd, fixed)
        return [("main", "", grid, rnd, fixed)]
    if "grid" in data:
        raise InputFileError(file, "grid", data["grid"],
                             "no top-level grid when blocks are given (put it in a block)")
    raw = data["blocks"]
    if not isinstance(raw, list) or not raw:
        raise InputFileError(file, "blocks", raw, "a non-empty list of {name, grid, random, "
                             "fixed}")
    base_random = _random(file, top_random, "random")
    base_fixed = _fixed(file, top_fixed, "fixed")
    _disjoint(file, "", {}, base_random, base_fixed)
    out = []
    seen = set()
    for n, b in enumerate(raw):
        where = f"blocks[{n}]"
        if not isinstance(b, dict):
            raise InputFileError(file, where, b, "a mapping with name, grid, random, fixed")
        for key in b:
            if key not in _BLOCK_KEYS:
                raise InputFileError(file, f"{where}.{key}", b[key],
                                     "one of the keys " + ", ".join(_BLOCK_KEYS))
        name = b.get("name", f"block{n + 1}")
        if not isinstance(name, str) or not name or name in seen:
            raise InputFileError(file, f"{where}.name", name, "a non-empty string, unique")
        seen.add(name)
        grid = _grid(file, b.get("grid", {}), f"{where}.grid")
        own_random = _random(file, b.get("random"), f"{where}.random")
        own_fixed = _fixed(file, b.get("fixed", {}), f"{where}.fixed")
        _disjoint(file, where + ".", grid, own_random, own_fixed)
        # the top-level entries are defaults: a factor the block sets itself is the block's
        mine = set(grid) | set(own_random["factors"]) | set(own_fixed)
        given = b.get("random") if isinstance(b.get("random"), dict) else {}
        rnd = {"n": own_random["n"] if "n" in given else base_random["n"],
               "paired": own_random["paired"] if "paired" in given else base_random["paired"],
               "factors": {**{k: v for k, v in base_random["factors"].items() if k not in mine},
                           **own_random["factors"]}}
        fixed = {**{k: v for k, v in base_fixed.items() if k not in mine}, **own_fixed}
        out.append((name, where + ".", grid, rnd, fixed))
    return out


def _disjoint(file: Path, where: str, grid: dict, rnd: dict, fixed: dict) -> None:
    for name in rnd["factors"]:
        if name in grid:
            raise InputFileError(file, f"{where}random.factors[{name!r}]", name,
                                 "a factor that is not also in grid")
    for name in fixed:
        if name in grid or name in rnd["factors"]:
            raise InputFileError(file, f"{where}fixed[{name!r}]", name,
                                 "a factor that is not also in grid or random")


def _grid(file: Path, raw: Any, where: str) -> dict[str, list]:
    if not isinstance(raw, dict):
        raise InputFileError(file, where, raw, '{"factor": [values] or {"linspace": [a, b, n]}}')
    out = {}
    for name, values in raw.items():
        w = f"{where}[{name!r}]"
        if isinstance(values, dict):
            if list(values) != ["linspace"]:
                raise InputFileError(file, w, values, '[values] or {"linspace": [first, last, '
                                     'count]}')
            args = values["linspace"]
            if not (isinstance(args, list) and len(args) == 3 and all(map(finite, args))
                    and isinstance(args[2], int) and not isinstance(args[2], bool)
                    and args[2] >= 1):
                raise InputFileError(file, f"{w}.linspace", args,
                                     "[first, last, count] with finite numbers and count >= 1")
            values = [float(round(v, 12)) for v in np.linspace(args[0], args[1], args[2])]
        if not isinstance(values, list) or not values:
            raise InputFileError(file, w, values, "a non-empty list of numbers")
        for i, v in enumerate(values):
            if not finite(v):
                raise InputFileError(file, f"{w}[{i}]", v, "a finite number")
        out[str(name)] = list(values)
    return out


def _random(file: Path, raw: Any, where: str) -> dict:
    if raw is None:
        return {"n": 1, "paired": False, "factors": {}}
    if not isinstance(raw, dict):
        raise InputFileError(file, where, raw, '{"n": samples, "paired": false, "factors": '
                             '{factor: distribution}}')
    for key in raw:
        if key not in _RANDOM_KEYS:
            raise InputFileError(file, f"{where}.{key}", raw[key],
                                 "one of the keys " + ", ".join(_RANDOM_KEYS))
    n = raw.get("n", 1)
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise InputFileError(file, f"{where}.n", n, "an integer >= 1 (samples per grid point)")
    paired = raw.get("paired", False)
    if not isinstance(paired, bool):
        raise InputFileError(file, f"{where}.paired", paired, "true or false")
    factors = raw.get("factors", {})
    if not isinstance(factors, dict):
        raise InputFileError(file, f"{where}.factors", factors, "{factor: distribution}")
    out = {}
    allowed = ('{"uniform": [lo, hi]}, {"normal": [mean, sd]}, {"integers": [lo, hi]} or '
               '{"choice": [values]}')
    for name, dist in factors.items():
        w = f"{where}.factors[{name!r}]"
        if not isinstance(dist, dict) or len(dist) != 1 or next(iter(dist)) not in _DISTS:
            raise InputFileError(file, w, dist, allowed)
        kind, args = next(iter(dist.items()))
        if not isinstance(args, list) or not args or not all(map(finite, args)) or \
                (_DISTS[kind] is not None and len(args) != _DISTS[kind]):
            raise InputFileError(file, f"{w}.{kind}", args, allowed + ", with finite numbers")
        if kind in ("uniform", "integers") and args[0] > args[1]:
            raise InputFileError(file, f"{w}.{kind}", args, "[lo, hi] with lo <= hi")
        if kind == "integers" and not all(float(a).is_integer() for a in args):
            raise InputFileError(file, f"{w}.{kind}", args, "[lo, hi], integers")
        if kind == "normal" and args[1] < 0:
            raise InputFileError(file, f"{w}.{kind}", args, "[mean, sd] with sd >= 0")
        out[str(name)] = (kind, list(args))
    return {"n": n, "paired": paired, "factors": out}


def _fixed(file: Path, raw: Any, where: str) -> dict:
    if not isinstance(raw, dict):
        raise InputFileError(file, where, raw, "{factor: value}")
    for name, v in raw.items():
        if not finite(v):
            raise InputFileError(file, f"{where}[{name!r}]", v, "a finite number")
    return {str(k): v for k, v in raw.items()}


def _check_first(file: Path, case: Case) -> None:
    """Load the first generated case as a scenario: a problem the factor checks did not catch
    (a combination) is reported against the spec."""
    from ..scenario import load_scenario

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / f"{case.id}.json"
        path.write_text(case.text, encoding="utf-8")
        try:
            load_scenario(path)
        except InputFileError as e:
            raise InputFileError(file, f"(case {case.id}) {e.field}", e.value, e.allowed) \
                from None
