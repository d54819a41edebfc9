"""Case synthesis: a spec's factor values into one scenario per case, each with its own seed.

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

A case's seed derives from the spec's seed and the case index (:func:`case_seed`); random draws
come from a generator seeded by (seed, case index), or with ``paired`` by (seed, block, sample
index), so every grid point sees the same draws.
"""
from __future__ import annotations

import copy
import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ...components.params import ParameterError, is_number, names_text, param_names, with_values
from ..errors import InputFileError

__all__ = ["FAULT_FACTORS", "GUST_FACTORS", "SPECIAL_FACTORS", "Case", "CaseBuilder", "draw",
           "case_seed", "finite"]

FAULT_FACTORS = ("fault.rotor", "fault.time", "fault.loe")
GUST_FACTORS = ("gust.time", "gust.duration", "gust.force", "gust.moment", "gust.direction")
SPECIAL_FACTORS = FAULT_FACTORS + GUST_FACTORS
_SPECIAL = SPECIAL_FACTORS
_PLANT = "plant"


def finite(v: Any) -> bool:
    """A finite int or float (not a bool)."""
    return is_number(v) and math.isfinite(v)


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


def draw(rng: np.random.Generator, kind: str, args: list):
    if kind == "uniform":
        return float(rng.uniform(args[0], args[1]))
    if kind == "normal":
        return float(rng.normal(args[0], args[1]))
    if kind == "integers":
        return int(rng.integers(int(args[0]), int(args[1]), endpoint=True))
    return args[int(rng.integers(0, len(args)))]


def case_seed(seed: int, index: int) -> int:
    return int(np.random.SeedSequence([seed, index]).generate_state(1, dtype=np.uint32)[0]
               & 0x7FFFFFFF)


class CaseBuilder:
    """Factor names and values against the base scenario's system; builds the cases."""

    def __init__(self, file: Path, base, end: float, step: float):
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
            raise InputFileError(self.file, where, name, f"a parameter of {model} (FMI name): "
                                 + names_text(sorted(self.params[model])))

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
            if len(self._ok) >= 4096:  # a bounded cache: cases are generated one at a time
                self._ok.clear()
            self._ok.add(key)
        scenario = _case_scenario(base_data, self.base.file, end, case_seed(seed, index),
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
        return Case("", index, block, case_seed(seed, index), factors, scenario)

    def _check_params(self, model: str, given: dict, bad: Callable) -> None:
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
                and is_number(value) and value > 0 and (best is None or ev["time"] < best[0]):
            best = (float(ev["time"]), int(var[6:-1]), float(value))
    return best
