"""Scenario campaigns: parameter sweeps and Monte Carlo runs of one base scenario.

    quadfdi sweep SPEC [--out DIR] [--workers N] [--scheduler tcp://HOST:PORT]
                       [--engine inprocess|cosim] [--quiet]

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

Factors (a factor appears in at most one of ``grid``, ``random``, ``fixed`` of a block):

``fault.rotor``  1..4 (0: no fault); ``fault.time`` onset, s; ``fault.loe`` loss of effectiveness
                 in [0, 1] (0: no fault). Together they make one override event of
                 ``plant.alpha[rotor]``; all three are needed once one is given, and the base's
                 own ``alpha`` events are then dropped.
``gust.time``, ``gust.duration`` (s), ``gust.force`` (N), ``gust.moment`` (N.m),
``gust.direction`` (deg from north towards east; default 0): a sharp-edged gust as in
                 ``ssp/scenarios/square_gust.json``: override events of ``plant.wind_force[1..2]``
                 = force (cos d, sin d) and ``plant.wind_moment[1..2]`` = moment (cos d, sin d) at
                 the gust time and resets at time + duration (none if that is past ``end``).
                 ``gust.time`` and ``gust.duration`` are needed once any gust factor is given; the
                 base's own wind events are then dropped. Times are rounded to the step grid.
``component.name`` any parameter of a component of the base's system, in FMI form
                 (``plant.m_body``, ``plant.pos0[1]``, ``detector.K_u3[1]``,
                 ``detector.isolation_threshold``), set in the case's ``parameters``.

Each case is one orchestrated run (:func:`.engine.run_scenario`) of the scenario written to
``DIR/cases/<id>.json`` (runnable on its own with ``quadfdi run``). Its results row holds the
case's factors and the summary fields of :data:`SUMMARY_COLUMNS`; the table is written to
``DIR/results.csv`` and ``DIR/results.parquet``, sorted by case id, and does not depend on the
number of workers or their order (only ``wall_time`` changes from run to run).

Nothing is lost: each finished case is appended (and fsynced) to ``DIR/progress.jsonl``; a
campaign started again on the same DIR skips the cases found there whose scenario and engine are
unchanged. A case that raises becomes a row with status ``failed`` and its error. A worker
process that dies mid-case: its case runs again in a new pool (up to :data:`MAX_ATTEMPTS` times,
then a ``failed`` row); on a Dask cluster the scheduler reruns the tasks of a dead worker itself.

Execution: a local pool of ``workers`` processes (default one per core) started with the
"spawn" method (FMU modules loaded by pythonfmu must not be inherited by forked workers), or with
``scheduler`` an existing Dask distributed cluster (one task per case, gathered as completed;
its workers need quadfdi installed, and the base's system at the same path unless it is the
project's own ``ssp/``).
"""
from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import multiprocessing
import os
import sys
import tempfile
import time
import uuid
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from .errors import InputFileError, QuadfdiError

__all__ = ["FAULT_FACTORS", "GUST_FACTORS", "SUMMARY_COLUMNS", "MAX_ATTEMPTS", "Case", "Spec",
           "CampaignResult", "load_spec", "run_campaign", "run_case", "read_progress",
           "write_table", "read_table", "summary_row", "TIMING_COLUMNS"]

FAULT_FACTORS = ("fault.rotor", "fault.time", "fault.loe")
GUST_FACTORS = ("gust.time", "gust.duration", "gust.force", "gust.moment", "gust.direction")
#: summary fields of a row, after the case's id, block, seed and factors
SUMMARY_COLUMNS = ("status", "error", "detected", "detection_delay", "detection_rotor",
                   "isolation_correct", "n_alarms", "false_alarm_time", "alarm_time_after_fault",
                   "tracking_rms", "tracking_max", "tracking_max_after_fault", "tracking_final",
                   "spin_rate", "stop_time", "wall_time")
#: the columns that change from run to run (everything else is determined by the spec)
TIMING_COLUMNS = ("wall_time",)
#: runs of one case in a local pool whose worker died, before the case is given up as failed
MAX_ATTEMPTS = 3

_TOP_KEYS = ("description", "base", "seed", "end", "grid", "random", "fixed", "blocks")
_BLOCK_KEYS = ("name", "grid", "random", "fixed")
_RANDOM_KEYS = ("n", "paired", "factors")
_DISTS = {"uniform": 2, "normal": 2, "integers": 2, "choice": None}
_SPECIAL = FAULT_FACTORS + GUST_FACTORS
_PLANT = "plant"


# ---------------------------------------------------------------------------------------- spec

@dataclass(frozen=True)
class Case:
    """One run of a campaign: its id, index, block, seed, factor values and scenario (a dict
    in the scenario format, written to ``cases/<id>.json``)."""

    id: str
    index: int
    block: str
    seed: int
    factors: dict
    scenario: dict

    @property
    def text(self) -> str:
        return json.dumps(self.scenario, indent=2, allow_nan=False) + "\n"

    @property
    def digest(self) -> str:
        return hashlib.sha256(self.text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Spec:
    """A checked sweep spec and its cases, in index order."""

    file: Path
    description: str
    base: Path
    seed: int
    cases: tuple[Case, ...]
    factor_names: tuple[str, ...]  # the factor columns: fault.*, gust.*, then parameters


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _finite(v: Any) -> bool:
    return _is_number(v) and math.isfinite(v)


def load_spec(path: str | Path) -> Spec:
    """Read and check a sweep spec and generate its cases; every problem is an
    :class:`InputFileError` naming the spec file, the field, the value and what is allowed."""
    from .scenario import load_scenario, read_mapping

    file = Path(path)
    if file.suffix.lower() not in (".json", ".yaml", ".yml"):
        raise InputFileError(file, "(file)", file.name, "a .json, .yaml or .yml sweep spec")
    if not file.is_file():
        raise InputFileError(file, "(file)", str(file), "an existing sweep spec file")
    data = read_mapping(file)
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
    if not _finite(end) or end <= 0:
        raise InputFileError(file, "end", end, "a finite number > 0, s")
    n_steps = round(end / step)
    if n_steps < 1 or abs(n_steps * step - end) > 1e-9 * end:
        raise InputFileError(file, "end", end, f"a multiple of the base's stepSize = {step:g} s")
    end = float(end)

    blocks = _blocks(file, data)
    checker = _Checker(file, base_scenario, end, step)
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
                        values[fname] = _draw(rng, dist, args)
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
            if not (isinstance(args, list) and len(args) == 3 and all(map(_finite, args))
                    and isinstance(args[2], int) and not isinstance(args[2], bool)
                    and args[2] >= 1):
                raise InputFileError(file, f"{w}.linspace", args,
                                     "[first, last, count] with finite numbers and count >= 1")
            values = [float(round(v, 12)) for v in np.linspace(args[0], args[1], args[2])]
        if not isinstance(values, list) or not values:
            raise InputFileError(file, w, values, "a non-empty list of numbers")
        for i, v in enumerate(values):
            if not _finite(v):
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
        if not isinstance(args, list) or not args or not all(map(_finite, args)) or \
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
        if not _finite(v):
            raise InputFileError(file, f"{where}[{name!r}]", v, "a finite number")
    return {str(k): v for k, v in raw.items()}


def _draw(rng: np.random.Generator, kind: str, args: list):
    if kind == "uniform":
        return float(rng.uniform(args[0], args[1]))
    if kind == "normal":
        return float(rng.normal(args[0], args[1]))
    if kind == "integers":
        return int(rng.integers(int(args[0]), int(args[1]), endpoint=True))
    return args[int(rng.integers(0, len(args)))]


def _case_seed(seed: int, index: int) -> int:
    return int(np.random.SeedSequence([seed, index]).generate_state(1, dtype=np.uint32)[0]
               & 0x7FFFFFFF)


class _Checker:
    """Factor names and values against the base scenario's system; builds the cases."""

    def __init__(self, file: Path, base, end: float, step: float):
        from ..components.base import param_names

        self.file, self.base, self.end, self.step = file, base, end, step
        self.models = base.classes
        self.params = {m: set(param_names(p)) for m, p in base.params.items()}
        self._ok: set = set()

    def name(self, name: str, where: str) -> None:
        if name in _SPECIAL:
            return
        model, dot, pname = name.partition(".")
        if name.split(".", 1)[0] in ("fault", "gust"):
            group = FAULT_FACTORS if model == "fault" else GUST_FACTORS
            raise InputFileError(self.file, where, name, "one of " + ", ".join(group))
        if not dot or model not in self.models:
            raise InputFileError(self.file, where, name, "fault.*, gust.* or a parameter "
                                 "component.name of one of the components: "
                                 + ", ".join(self.models))
        if pname not in self.params[model]:
            from .scenario import _names

            raise InputFileError(self.file, where, name, f"a parameter of {model} (FMI name): "
                                 + _names(sorted(self.params[model])))

    def _where(self, name, where, grid, rnd, fixed) -> str:
        part = "grid" if name in grid else "random.factors" if name in rnd["factors"] else "fixed"
        return f"{where}{part}[{name!r}]"

    def _on_grid(self, t: float) -> float:
        return round(round(t / self.step) * self.step, 9)

    def case(self, index, block, seed, values, base_data, where, grid, rnd, fixed) -> Case:
        file, end = self.file, self.end

        def bad(name, allowed):
            raise InputFileError(file, self._where(name, where, grid, rnd, fixed),
                                 values[name], allowed + f" (case {index})")

        factors = dict(values)
        # the fault
        fault = None
        if "fault.rotor" in values:
            rotor, t, loe = values["fault.rotor"], values["fault.time"], values["fault.loe"]
            if not float(rotor).is_integer() or not 0 <= rotor <= 4:
                bad("fault.rotor", "a rotor 1..4, or 0 for no fault")
            if not 0.0 <= loe <= 1.0:
                bad("fault.loe", "a loss of effectiveness within [0, 1] (0: no fault)")
            if not 0.0 <= t <= end:
                bad("fault.time", f"an onset within [0, end = {end:g}] s")
            factors["fault.rotor"] = int(rotor)
            factors["fault.time"] = self._on_grid(t)
            if rotor and loe > 0:
                fault = (factors["fault.time"], int(rotor), float(loe))
        # the gust
        gust = None
        if "gust.time" in values:
            for name in ("gust.force", "gust.moment", "gust.direction"):
                factors.setdefault(name, 0.0)
            t, dur = values["gust.time"], values["gust.duration"]
            if not 0.0 <= t <= end:
                bad("gust.time", f"a start within [0, end = {end:g}] s")
            if dur < 0:
                bad("gust.duration", "a duration >= 0, s (0: no gust)")
            for name in ("gust.force", "gust.moment"):
                if name in values and values[name] < 0:
                    bad(name, "an amplitude >= 0 (gust.direction gives the direction)")
            t0 = self._on_grid(t)
            t1 = self._on_grid(t + dur)
            factors["gust.time"] = t0
            factors["gust.duration"] = round(t1 - t0, 9)
            if t1 > t0 and (factors["gust.force"] or factors["gust.moment"]):
                gust = (t0, t1, float(factors["gust.force"]), float(factors["gust.moment"]),
                        float(factors["gust.direction"]))
        # the parameters
        params = {n: v for n, v in values.items() if n not in _SPECIAL}
        by_model: dict[str, dict] = {}
        for n, v in params.items():
            model, _, pname = n.partition(".")
            by_model.setdefault(model, {})[pname] = v
        for model, given in by_model.items():
            key = (model, tuple(sorted(given.items())))
            if key in self._ok:
                continue
            self._check_params(model, given, lambda pname, allowed: bad(f"{model}.{pname}",
                                                                         allowed))
            self._ok.add(key)
        scenario = _case_scenario(base_data, self.base.file, end, _case_seed(seed, index),
                                  fault, gust, params, "fault.rotor" in values,
                                  "gust.time" in values)
        scenario["description"] = (f"case {index} ({block}): " + ", ".join(
            f"{n} = {_fmt(v)}" for n, v in factors.items()) if factors else
            f"case {index} ({block})")
        # the fault columns come from the scenario when the spec does not vary them
        if "fault.rotor" not in values:
            f = _fault_in(scenario)
            factors = {"fault.rotor": f[1] if f else None, "fault.time": f[0] if f else None,
                       "fault.loe": f[2] if f else None, **factors}
        return Case("", index, block, _case_seed(seed, index), factors, scenario)

    def _check_params(self, model: str, given: dict, bad: Callable) -> None:
        from ..components.base import ParameterError, with_values

        cls = self.models[model]
        try:
            p = with_values(self.base.params[model], given)
            cls(p)
        except ParameterError as e:
            name = e.name if e.name in given else next(iter(given))
            bad(name, f"{model}.{e.name} {e.allowed}")
        except KeyError as e:
            bad(next(iter(given)), f"a parameter of {model} ({e})")


def _fmt(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _resolved(ev: dict, defaults: dict, key: str):
    return ev.get(key, defaults.get(key))


def _case_scenario(base_data: dict, base_file: Path, end: float, seed: int, fault, gust,
                   params: dict, drop_faults: bool, drop_wind: bool) -> dict:
    data = copy.deepcopy(base_data)
    data.pop("description", None)
    out: dict[str, Any] = {"description": ""}
    defaults = data.get("defaults", {})
    events = []
    for ev in data.get("events", []):
        model, var = _resolved(ev, defaults, "model"), str(_resolved(ev, defaults, "variable"))
        if model == _PLANT and ((drop_faults and var.startswith("alpha["))
                                or (drop_wind and var.startswith(("wind_force[",
                                                                   "wind_moment[")))):
            continue
        events.append(ev)
    if gust is not None:
        t0, t1, force, moment, direction = gust
        c, s = math.cos(math.radians(direction)), math.sin(math.radians(direction))
        comps = [(f"wind_force[{i}]", round(force * u, 12)) for i, u in ((1, c), (2, s))] + \
            [(f"wind_moment[{i}]", round(moment * u, 12)) for i, u in ((1, c), (2, s))]
        comps = [(v, x) for v, x in comps if x != 0.0]
        for var, x in comps:
            events.append({"time": t0, "model": _PLANT, "variable": var, "action": "override",
                           "value": x})
        if t1 <= end:
            for var, _ in comps:
                events.append({"time": t1, "model": _PLANT, "variable": var, "action": "reset"})
    if fault is not None:
        t, rotor, loe = fault
        events.append({"time": t, "model": _PLANT, "variable": f"alpha[{rotor}]",
                       "action": "override", "value": loe})
    out["end"] = end
    for key in ("stepSize", "defaults"):
        if key in data:
            out[key] = data[key]
    out["events"] = events
    parameters = dict(data.get("parameters", {}))
    for name, v in params.items():
        parameters[name] = v
    if parameters:
        out["parameters"] = parameters
    out["seed"] = seed
    if "system" in data:
        out["system"] = str((base_file.parent / data["system"]).resolve())
    return out


def _fault_in(scenario: dict):
    """(onset, rotor, loe) of the first alpha override/bias > 0 of a scenario dict, or None."""
    defaults = scenario.get("defaults", {})
    best = None
    for ev in scenario.get("events", []):
        if _resolved(ev, defaults, "model") != _PLANT:
            continue
        var = str(_resolved(ev, defaults, "variable"))
        value = ev.get("value")
        if var.startswith("alpha[") and _resolved(ev, defaults, "action") in ("override", "bias") \
                and _is_number(value) and value > 0 and (best is None or ev["time"] < best[0]):
            best = (float(ev["time"]), int(var[6:-1]), float(value))
    return best


def _check_first(file: Path, case: Case) -> None:
    """Load the first generated case as a scenario: a problem the factor checks did not catch
    (a combination) is reported against the spec."""
    from .scenario import load_scenario

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / f"{case.id}.json"
        path.write_text(case.text, encoding="utf-8")
        try:
            load_scenario(path)
        except InputFileError as e:
            raise InputFileError(file, f"(case {case.id}) {e.field}", e.value, e.allowed) \
                from None


# ------------------------------------------------------------------------------------- one case

def summary_row(summary: dict) -> dict:
    """The summary fields of a results row from :func:`.engine.run_scenario`'s summary."""
    status = summary.get("status", "failed")
    fault = summary.get("fault")
    onset = fault["onset"] if fault else None
    stop = summary.get("stop_time")
    alarms = summary.get("alarms") or []
    det = summary.get("detection")
    tr = summary.get("tracking") or {}

    def overlap(lo, hi):
        total = 0.0
        for a, b in alarms:
            b = stop if b is None else b
            total += max(0.0, min(b, hi) - max(a, lo))
        return round(total, 9)

    row = {
        "status": status,
        "error": summary.get("error") or summary.get("reason"),
        "detected": (int(det is not None) if fault else None),
        "detection_delay": det["delay"] if det else None,
        "detection_rotor": det["rotor"] if det else None,
        "isolation_correct": int(det["rotor"] == fault["rotor"]) if det and fault else None,
        "n_alarms": len(alarms) if stop is not None else None,
        "false_alarm_time": (overlap(0.0, onset if onset is not None else stop)
                             if stop is not None else None),
        "alarm_time_after_fault": overlap(onset, stop) if onset is not None and stop is not None
        else None,
        "tracking_rms": tr.get("rms"),
        "tracking_max": tr.get("max"),
        "tracking_max_after_fault": tr.get("max_after_fault"),
        "tracking_final": tr.get("final"),
        "spin_rate": (summary.get("spin_rate") or {}).get("mean_last_2s"),
        "stop_time": stop,
        "wall_time": None,
    }
    return row


def _failed_row(error: str) -> dict:
    row = {c: None for c in SUMMARY_COLUMNS}
    row["status"] = "failed"
    row["error"] = " ".join(str(error).split())
    return row


def run_case(task: dict) -> dict:
    """Run one case (in a worker): ``task`` has ``case``, ``text`` (the scenario JSON),
    ``path`` (its file in DIR/cases, used when it holds the same text), ``engine``, ``hook``
    (a callable run first, for tests) and ``marker_dir`` (a file ``<case>`` there marks the
    case as running). Returns ``{"case", "row", "pid"}``; never raises for a case's error."""
    marker = None
    if task.get("marker_dir"):
        marker = Path(task["marker_dir"]) / task["case"]
        marker.write_text(f"{os.getpid()}\n", encoding="utf-8")
    t0 = time.perf_counter()
    try:
        hook = task.get("hook")
        if hook is not None:
            hook(task)
        from .engine import run_scenario

        path = Path(task["path"]) if task.get("path") else None
        if path is not None and path.is_file() and path.read_text(encoding="utf-8") == task["text"]:
            summary = run_scenario(path, engine=task["engine"], quiet=True, plots=False)
        else:  # e.g. a remote Dask worker: the case as a file of its own
            with tempfile.TemporaryDirectory() as d:
                path = Path(d) / f"{task['case']}.json"
                path.write_text(task["text"], encoding="utf-8")
                summary = run_scenario(path, engine=task["engine"], quiet=True, plots=False)
        row = summary_row(summary)
    except Exception as e:  # a case's failure is a row, never the campaign's end
        row = _failed_row(f"{type(e).__name__}: {e}")
    row["wall_time"] = round(time.perf_counter() - t0, 6)
    if marker is not None:
        try:
            marker.unlink()
        except OSError:
            pass
    return {"case": task["case"], "row": row, "pid": os.getpid()}


# ------------------------------------------------------------------------------------- progress

def read_progress(path: str | Path) -> dict[str, dict]:
    """``{case id: record}`` of DIR/progress.jsonl (the last record of a case wins; a line cut
    short by an interrupted write is ignored)."""
    path = Path(path)
    out: dict[str, dict] = {}
    if not path.is_file():
        return out
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(rec, dict) and isinstance(rec.get("case"), str) and \
                isinstance(rec.get("row"), dict):
            out[rec["case"]] = rec
    return out


class _ProgressLog:
    """DIR/progress.jsonl, appended and fsynced as each case finishes."""

    def __init__(self, path: Path):
        self.path = path
        # a line cut short by a kill would glue to the next record: start on a fresh line
        if path.is_file() and path.stat().st_size:
            with path.open("rb") as f:
                f.seek(-1, os.SEEK_END)
                if f.read(1) != b"\n":
                    with path.open("ab") as g:
                        g.write(b"\n")
        self._f = path.open("a", encoding="utf-8")

    def append(self, record: dict) -> None:
        self._f.write(json.dumps(record, allow_nan=False, separators=(",", ":")) + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())

    def close(self) -> None:
        self._f.close()


class _Bar:
    """A one-line progress bar on stderr, only when it is a terminal."""

    def __init__(self, total: int, done: int, enabled: bool, stream=None):
        self.stream = stream or sys.stderr
        self.enabled = enabled and getattr(self.stream, "isatty", lambda: False)()
        self.total, self.done, self.start_done = total, done, done
        self.bad = 0
        self.t0 = time.monotonic()
        self._draw()

    def update(self, row: dict) -> None:
        self.done += 1
        self.bad += row.get("status") == "failed"
        self._draw()

    def _draw(self) -> None:
        if not self.enabled:
            return
        frac = self.done / self.total if self.total else 1.0
        width = 30
        fill = int(round(frac * width))
        elapsed = time.monotonic() - self.t0
        ran = self.done - self.start_done
        left = elapsed / ran * (self.total - self.done) if ran else None
        eta = f", ~{_hms(left)} left" if left is not None and self.done < self.total else ""
        bad = f", {self.bad} failed" if self.bad else ""
        line = (f"[{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} cases{bad}, "
                f"{_hms(elapsed)}{eta}")
        self.stream.write("\r" + line.ljust(getattr(self, "_width", 0)))
        self._width = len(line)
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


def _hms(s: float) -> str:
    s = int(s)
    if s >= 3600:
        return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"
    return f"{s // 60}:{s % 60:02d}"


# ------------------------------------------------------------------------------------- runners

def _run_local(tasks: list[dict], workers: int, on_result: Callable[[dict, int], None],
               marker_dir: Path, max_attempts: int) -> None:
    """Run ``tasks`` on a spawn pool; a pool broken by a dying worker is replaced and the
    unfinished tasks resubmitted (a task that was running when the pool broke counts an attempt;
    after ``max_attempts`` it becomes a failed row)."""
    ctx = multiprocessing.get_context("spawn")
    remaining = {t["case"]: t for t in tasks}
    attempts = {t["case"]: 0 for t in tasks}
    breaks = 0
    while remaining:
        pool = ProcessPoolExecutor(max_workers=max(1, min(workers, len(remaining))),
                                   mp_context=ctx)
        broken = False
        try:
            futures = {pool.submit(run_case, t): cid for cid, t in remaining.items()}
            for f in as_completed(futures):
                cid = futures[f]
                try:
                    res = f.result()
                except BrokenProcessPool:
                    broken = True
                    continue
                del remaining[cid]
                on_result(res, attempts[cid] + 1)
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)
            raise
        pool.shutdown(wait=True)
        if not broken:
            break
        breaks += 1
        suspects = [cid for cid in remaining if (marker_dir / cid).exists()]
        for cid in suspects:
            (marker_dir / cid).unlink()
            attempts[cid] += 1
            if attempts[cid] >= max_attempts:
                del remaining[cid]
                row = _failed_row(f"the worker process died running this case "
                                  f"({attempts[cid]} attempts)")
                on_result({"case": cid, "row": row, "pid": None}, attempts[cid])
        if not suspects and breaks >= max_attempts:  # dying outside any case: give up
            for cid in list(remaining):
                del remaining[cid]
                on_result({"case": cid, "row": _failed_row("the worker pool kept breaking"),
                           "pid": None}, attempts[cid])


def _run_dask(tasks: list[dict], address: str, on_result: Callable[[dict, int], None],
              timeout: float = 20.0) -> None:
    """One Dask task per case on the cluster at ``address``, gathered as completed."""
    try:
        from dask.distributed import Client, as_completed as dask_completed
    except ImportError as e:  # pragma: no cover - a dependency
        raise QuadfdiError(f"--scheduler needs dask[distributed] ({e})") from None
    host, port = _host_port(address)
    if host is not None:  # fail fast when nothing listens there
        import socket

        try:
            socket.create_connection((host, port), timeout=min(timeout, 5.0)).close()
        except OSError as e:
            raise QuadfdiError(f"cannot connect to the Dask scheduler at {address!r}: "
                               f"{type(e).__name__}: {e}") from None
    try:
        client = Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as e:
        raise QuadfdiError(f"cannot connect to the Dask scheduler at {address!r}: "
                           f"{type(e).__name__}: {e}") from None
    token = uuid.uuid4().hex[:8]
    try:
        futures = {}
        for t in tasks:
            f = client.submit(run_case, t, key=f"quadfdi-case-{t['case']}-{token}", pure=False)
            futures[f.key] = (f, t["case"])
        for f in dask_completed([f for f, _ in futures.values()], loop=client.loop):
            cid = futures[f.key][1]
            try:
                res = f.result()
            except Exception as e:  # e.g. KilledWorker: the task's workers kept dying
                res = {"case": cid, "row": _failed_row(f"dask: {type(e).__name__}: {e}"),
                       "pid": None}
            f.release()
            on_result(res, 1)
    finally:
        client.close()


def _host_port(address: str) -> tuple[str | None, int]:
    """(host, port) of a tcp:// address, else (None, 0)."""
    scheme, _, rest = address.partition("://")
    if scheme != "tcp":
        return None, 0
    host, _, port = rest.rpartition(":")
    try:
        return host.strip("[]") or "127.0.0.1", int(port.split("/")[0])
    except ValueError:
        raise QuadfdiError(f"scheduler address {address!r} is not allowed: tcp://HOST:PORT") \
            from None


@dataclass
class CampaignResult:
    """What :func:`run_campaign` did: the table's rows (sorted by case id), the folder, the
    numbers of cases run now and taken from an earlier run, the report's files and text."""

    spec: Spec
    out: Path
    rows: list[dict]
    columns: list[str]
    ran: int
    skipped: int
    wall_time: float
    files: list[Path] = field(default_factory=list)
    summary: str = ""


def run_campaign(spec: str | Path | Spec, out: str | Path | None = None, *,
                 workers: int | None = None, scheduler: str | None = None,
                 engine: str = "inprocess", quiet: bool = False, report: bool = True,
                 case_hook: Callable[[dict], None] | None = None,
                 max_attempts: int = MAX_ATTEMPTS, progress_stream=None) -> CampaignResult:
    """Run (or resume) the campaign of ``spec`` into ``out`` (default results/<spec stem>).

    ``workers`` local processes (default one per core; 0: in this process), or the Dask cluster
    at ``scheduler``. ``case_hook`` is called in the worker with the task before each case
    (tests use it to make a worker die). Writes DIR/cases/, DIR/progress.jsonl,
    DIR/results.csv and .parquet, and with ``report`` the plots and DIR/summary.txt; prints the
    summary unless ``quiet``.
    """
    from .engine import ENGINES

    if engine not in ENGINES:
        raise QuadfdiError(f"engine {engine!r} is not allowed: one of {', '.join(ENGINES)}")
    if workers is not None and (not isinstance(workers, int) or workers < 0):
        raise QuadfdiError(f"workers = {workers!r} is not allowed: an integer >= 0")
    t_start = time.perf_counter()
    spec = spec if isinstance(spec, Spec) else load_spec(spec)
    out = Path(out) if out is not None else Path("results") / spec.file.stem
    cases_dir = out / "cases"
    cases_dir.mkdir(parents=True, exist_ok=True)
    for c in spec.cases:
        p = cases_dir / f"{c.id}.json"
        text = c.text
        if not p.is_file() or p.read_text(encoding="utf-8") != text:
            p.write_text(text, encoding="utf-8")
    (out / "campaign.json").write_text(json.dumps({
        "spec": str(spec.file.resolve()), "description": spec.description,
        "base": str(spec.base), "seed": spec.seed, "cases": len(spec.cases),
        "factors": list(spec.factor_names), "engine": engine}, indent=2) + "\n",
        encoding="utf-8")

    progress_path = out / "progress.jsonl"
    done: dict[str, dict] = {}
    for cid, rec in read_progress(progress_path).items():
        done[cid] = rec
    by_id = {c.id: c for c in spec.cases}
    finished = {cid: rec["row"] for cid, rec in done.items()
                if cid in by_id and rec.get("digest") == by_id[cid].digest
                and rec.get("engine") == engine}
    pending = [c for c in spec.cases if c.id not in finished]
    if engine == "cosim" and pending:
        _prebuild_fmus(spec)

    marker_dir = out / "running"
    marker_dir.mkdir(exist_ok=True)
    for stale in marker_dir.iterdir():
        stale.unlink()
    tasks = [{"case": c.id, "text": c.text, "path": str((cases_dir / f"{c.id}.json").resolve()),
              "engine": engine, "hook": case_hook,
              "marker_dir": None if scheduler else str(marker_dir.resolve())}
             for c in pending]

    log = _ProgressLog(progress_path)
    bar = _Bar(len(spec.cases), len(finished), not quiet, progress_stream)

    def on_result(res: dict, attempts: int) -> None:
        cid = res["case"]
        row = res["row"]
        log.append({"case": cid, "digest": by_id[cid].digest, "engine": engine,
                    "attempts": attempts, "pid": res.get("pid"), "row": row})
        finished[cid] = row
        bar.update(row)

    try:
        if scheduler:
            _run_dask(tasks, scheduler, on_result)
        elif workers == 0:
            for t in tasks:
                on_result(run_case(t), 1)
        else:
            _run_local(tasks, workers or os.cpu_count() or 1, on_result, marker_dir,
                       max_attempts)
    finally:
        bar.close()
        log.close()
    try:
        marker_dir.rmdir()
    except OSError:
        pass

    columns = ["case", "block", "seed", *spec.factor_names, *SUMMARY_COLUMNS]
    rows = []
    for c in spec.cases:
        row = {"case": c.id, "block": c.block, "seed": c.seed}
        row.update({n: c.factors.get(n) for n in spec.factor_names})
        row.update({k: finished[c.id].get(k) for k in SUMMARY_COLUMNS})
        rows.append(row)
    write_table(rows, columns, out)
    result = CampaignResult(spec=spec, out=out, rows=rows, columns=columns, ran=len(pending),
                            skipped=len(spec.cases) - len(pending),
                            wall_time=time.perf_counter() - t_start)
    if report:
        from .campaign_report import write_report

        result.files, result.summary = write_report(rows, out, spec=spec, result=result)
        if not quiet:
            print(result.summary)
    return result


def _prebuild_fmus(spec: Spec) -> None:
    """Build the project's FMUs once here rather than in every worker at the same time."""
    from .cosim import locate_fmu
    from .scenario import load_scenario

    system = load_scenario(spec.base).system
    for e in system.elements:
        locate_fmu(system, e)


# ---------------------------------------------------------------------------------------- table

def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    return str(v)


def write_table(rows: Sequence[dict], columns: Sequence[str], out: Path) -> list[Path]:
    """DIR/results.csv (empty cell for none) and DIR/results.parquet (pyarrow)."""
    import csv

    out = Path(out)
    files = [out / "results.csv"]
    with files[0].open("w", encoding="utf-8", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(columns)
        for row in rows:
            w.writerow([_cell(row.get(c)) for c in columns])
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:  # pragma: no cover - a dependency
        return files
    arrays = {}
    for c in columns:
        values = [row.get(c) for row in rows]
        kinds = {type(v) for v in values if v is not None}
        if kinds <= {int} and kinds:
            arrays[c] = pa.array(values, type=pa.int64())
        elif kinds <= {int, float} and kinds:
            arrays[c] = pa.array([None if v is None else float(v) for v in values],
                                 type=pa.float64())
        else:
            arrays[c] = pa.array([None if v is None else str(v) for v in values],
                                 type=pa.string())
    pq.write_table(pa.table(arrays), out / "results.parquet")
    files.append(out / "results.parquet")
    return files


def read_table(path: str | Path) -> list[dict]:
    """The rows of a results.csv, values as int, float or str (None for an empty cell)."""
    import csv

    def conv(s: str):
        if s == "":
            return None
        try:
            return int(s)
        except ValueError:
            pass
        try:
            return float(s)
        except ValueError:
            return s

    with Path(path).open(encoding="utf-8", newline="") as f:
        return [{k: conv(v) for k, v in row.items()} for row in csv.DictReader(f)]
