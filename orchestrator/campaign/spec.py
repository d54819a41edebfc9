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

Size before expansion: :func:`load_spec` counts a spec's cases from its blocks (grid points x
samples) before it generates any, and refuses a spec of more than ``max_cases`` (default
:data:`MAX_CASES`) with its count. The cases (:class:`Cases`) are generated on demand, one at a
time, from their index: iterating over them, or taking ``cases[i]``, holds no list of cases,
and a ``linspace`` holds no list of its values. :func:`load_spec` checks every grid value (the
first case that uses it) and the first case as a scenario; a case is checked in full when it is
generated (a random draw out of range is reported then, naming the case; a campaign generates
every case before it runs any).
"""
from __future__ import annotations

import bisect
import hashlib
import itertools
import json
import math
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from ..errors import InputFileError
from .synthesis import (FAULT_FACTORS, GUST_FACTORS, SPECIAL_FACTORS, Case, CaseBuilder, draw,
                        finite)

__all__ = ["Spec", "Cases", "Linspace", "load_spec", "MAX_CASES"]

_TOP_KEYS = ("description", "base", "seed", "end", "grid", "random", "fixed", "blocks")
_BLOCK_KEYS = ("name", "grid", "random", "fixed")
_RANDOM_KEYS = ("n", "paired", "factors")
_DISTS = {"uniform": 2, "normal": 2, "integers": 2, "choice": None}
_SPECIAL = SPECIAL_FACTORS

#: the most cases a spec may have unless the caller allows more (``load_spec(max_cases=...)``,
#: ``quadfdi sweep --max-cases N``): a campaign's table and its progress records are held in
#: memory at the end (about 3.5 kB a case), and its case files take about 1.5 kB each
MAX_CASES = 100_000


@dataclass(frozen=True)
class Spec:
    """A checked sweep spec: its cases (generated on demand, in index order), the factor
    columns (fault.*, gust.*, then parameters) and ``digest``, which names what the cases are
    made of (the spec's content but its description, and the base scenario's content)."""

    file: Path
    description: str
    base: Path
    seed: int
    cases: "Cases"
    factor_names: tuple[str, ...]
    digest: str


class Linspace(Sequence):
    """``{"linspace": [first, last, count]}`` without its values in memory: ``self[i]`` is
    ``numpy.linspace(first, last, count)[i]`` (the same float, computed the same way) rounded
    to 12 decimals."""

    def __init__(self, first: float, last: float, count: int):
        self.first, self.last, self.count = float(first), float(last), int(count)

    def __len__(self) -> int:
        return self.count

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(self.count))]
        if i < 0:
            i += self.count
        if not 0 <= i < self.count:
            raise IndexError(i)
        div = self.count - 1
        delta = self.last - self.first
        if div > 0 and i == div:
            y = self.last
        elif div > 0:
            step = delta / div
            y = (i / div * delta if step == 0 else i * step) + self.first
        else:
            y = i * delta + self.first
        return float(round(np.float64(y), 12))  # numpy's rounding, as the list had

    def __repr__(self) -> str:
        return f"Linspace({self.first!r}, {self.last!r}, {self.count})"


@dataclass(frozen=True)
class _Block:
    name: str
    where: str  # field prefix: "" or "blocks[i]."
    grid: dict[str, Sequence]
    rnd: dict
    fixed: dict
    start: int  # index of its first case
    count: int

    @property
    def sizes(self) -> list[int]:
        return [len(v) for v in self.grid.values()]


class Cases(Sequence):
    """A spec's cases in index order, each generated when asked for (:class:`.synthesis.Case`,
    id ``c0000``...); generating one that is not allowed raises the :class:`InputFileError`
    that names it."""

    def __init__(self, file: Path, seed: int, blocks: list[_Block], builder: CaseBuilder,
                 base_data: dict):
        self._file, self._seed, self._blocks = file, seed, blocks
        self._builder, self._base_data = builder, base_data
        self._count = blocks[-1].start + blocks[-1].count
        self._starts = [b.start for b in blocks]
        self.width = max(4, len(str(self._count - 1)))

    def __len__(self) -> int:
        return self._count

    def id(self, index: int) -> str:
        """The id of case ``index`` (without generating it)."""
        return f"c{index:0{self.width}d}"

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(self._count))]
        if i < 0:
            i += self._count
        if not 0 <= i < self._count:
            raise IndexError(i)
        b_index = bisect.bisect_right(self._starts, i) - 1
        block = self._blocks[b_index]
        point_index, sample = divmod(i - block.start, block.rnd["n"])
        point = []
        for values, size in zip(reversed(list(block.grid.values())), reversed(block.sizes)):
            point_index, k = divmod(point_index, size)  # the last factor varies fastest
            point.append(values[k])
        return self._case(i, b_index, block, tuple(reversed(point)), sample)

    def __iter__(self) -> Iterator[Case]:
        for b_index, block in enumerate(self._blocks):
            index = block.start
            points = itertools.product(*block.grid.values()) if block.grid else [()]
            for point in points:
                for sample in range(block.rnd["n"]):
                    yield self._case(index, b_index, block, point, sample)
                    index += 1

    def _case(self, index: int, b_index: int, block: _Block, point: tuple, sample: int) -> Case:
        grid, rnd, fixed, seed = block.grid, block.rnd, block.fixed, self._seed
        values: dict[str, Any] = dict(zip(grid, point))
        if rnd["factors"]:
            key = [seed, b_index, sample, 2] if rnd["paired"] else [seed, index, 1]
            rng = np.random.default_rng(np.random.SeedSequence(key))
            for fname, (dist, args) in rnd["factors"].items():
                values[fname] = draw(rng, dist, args)
        values.update(fixed)
        ordered = {n: values[n] for n in itertools.chain(grid, rnd["factors"], fixed)}
        case = self._builder.case(index, block.name, seed, ordered, self._base_data,
                                  block.where, grid, rnd, fixed)
        return replace(case, id=self.id(index))

    def first_uses(self) -> Iterator[int]:
        """The index of the first case that uses each distinct grid value (of a linspace: its
        first and last), block by block."""
        for block in self._blocks:
            n = block.rnd["n"]
            sizes = block.sizes
            for k, values in enumerate(block.grid.values()):
                stride = math.prod(sizes[k + 1:])
                picks = (0, len(values) - 1) if isinstance(values, Linspace) else \
                    range(len(values))
                seen = set()
                for v_index in picks:
                    v = values[v_index]
                    if v not in seen:
                        seen.add(v)
                        yield block.start + v_index * stride * n


def load_spec(path: str | Path, max_cases: int = MAX_CASES) -> Spec:
    """Read and check a sweep spec and size it: every problem is an :class:`InputFileError`
    naming the spec file, the field, the value and what is allowed, and so is a spec of more
    than ``max_cases`` cases (its count is in the message)."""
    from ..readfile import read_mapping
    from ..scenario import load_scenario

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

    raw_blocks = _blocks(file, data)
    blocks: list[_Block] = []
    start = 0
    for bname, where, grid, rnd, fixed in raw_blocks:
        count = math.prod(len(v) for v in grid.values()) * rnd["n"]
        blocks.append(_Block(bname, where, grid, rnd, fixed, start, count))
        start += count
    if start > max_cases:
        raise InputFileError(file, "(cases)", start, f"at most {max_cases} cases ("
                             + "; ".join(_size_text(b) for b in blocks) + "); allow more with "
                             "--max-cases N (max_cases)")

    checker = CaseBuilder(file, base_scenario, end, step)
    names: list[str] = list(FAULT_FACTORS)
    any_gust = False
    for b in blocks:
        grid, rnd, fixed, where = b.grid, b.rnd, b.fixed, b.where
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
        any_gust = any_gust or bool(given & set(GUST_FACTORS))
    if start < 1:
        raise InputFileError(file, "grid", data.get("grid"), "at least one case")
    cases = Cases(file, seed, blocks, checker, base_data)
    for index in cases.first_uses():
        cases[index]  # raises for a grid value that is not allowed
    _check_first(file, cases[0])
    present = [*FAULT_FACTORS, *(GUST_FACTORS if any_gust else ()),
               *(n for n in names if n not in _SPECIAL)]
    return Spec(file=file, description=description, base=base, seed=seed, cases=cases,
                factor_names=tuple(present), digest=_digest(data, base_data))


def _size_text(b: _Block) -> str:
    """``grid 4 x 1000 x 2500 x 2 samples`` (with the block's name when it has one)."""
    grid = " x ".join(str(n) for n in b.sizes) or "1 point"
    n = b.rnd["n"]
    name = f"{b.name}: " if b.where else ""
    return f"{name}grid {grid} x {n} sample{'s' if n > 1 else ''}"


def _digest(data: dict, base_data: dict) -> str:
    """What a spec's cases are made of: its content and its base scenario's content (but
    their descriptions, which no case holds, and the base's path), canonical JSON, SHA-256."""
    spec = {k: v for k, v in data.items() if k not in ("description", "base")}
    base = {k: v for k, v in base_data.items() if k != "description"}
    text = json.dumps({"spec": spec, "base": base}, sort_keys=True, allow_nan=False,
                      separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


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


def _grid(file: Path, raw: Any, where: str) -> dict[str, Sequence]:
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
            values = Linspace(*args)
        elif not isinstance(values, list) or not values:
            raise InputFileError(file, w, values, "a non-empty list of numbers")
        else:
            for i, v in enumerate(values):
                if not finite(v):
                    raise InputFileError(file, f"{w}[{i}]", v, "a finite number")
            values = list(values)
        out[str(name)] = values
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
