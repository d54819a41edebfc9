"""The figures of merit of a quadrotor run (``summary.json``), computed from every step, and the
fault and gust intervals of a scenario."""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Iterable, Sequence

from ..master import Observer, RunInfo, RunResult

__all__ = ["Summary", "write_summary", "fault_of", "fault_intervals", "gust_intervals",
           "finite_or_none", "run_fields"]


def fault_of(events: Iterable[Any], plant: str = "plant") -> dict | None:
    """``{onset, rotor, severity}`` of the first event that sets a ``plant.alpha[i]`` > 0
    (override, or a bias on the healthy value 0), or None."""
    for ev in sorted(events, key=lambda e: (e.step, e.index)):
        if ev.model == plant and ev.variable.startswith("alpha[") and \
                ev.action in ("override", "bias") and ev.value > 0:
            return {"onset": ev.time, "rotor": int(ev.variable[6:-1]),
                    "severity": float(ev.value)}
    return None


def fault_intervals(events: Iterable[Any], end: float,
                    plant: str = "plant") -> list[tuple[float, float, int, float]]:
    """``(t_start, t_end, rotor, alpha)`` for each interval with ``plant.alpha[i]`` > 0, from the
    scenario events (bias taken on the healthy value 0), up to ``end``, s."""
    level: dict[int, tuple[float, float]] = {}  # rotor -> (since, alpha)
    out = []
    for ev in sorted(events, key=lambda e: (e.step, e.index)):
        if ev.model != plant or not ev.variable.startswith("alpha["):
            continue
        rotor = int(ev.variable[6:-1])
        new = 0.0 if ev.action == "reset" else float(ev.value)
        if rotor in level:
            since, a = level.pop(rotor)
            if ev.time > since:
                out.append((since, ev.time, rotor, a))
        if new > 0.0:
            level[rotor] = (ev.time, new)
    for rotor, (since, a) in level.items():
        if end > since:
            out.append((since, end, rotor, a))
    return sorted(out)


def gust_intervals(wind_params: Any = None, events: Iterable[Any] = (), end: float = math.inf,
                   plant: str = "plant") -> list[tuple[float, float]]:
    """``(start, end)``, s, of each wind disturbance: the wind component's gust (non-zero
    amplitude and duration) and every interval in which a scenario event overrides or biases
    ``plant.wind_force[i]`` / ``plant.wind_moment[i]`` to a non-zero value, up to ``end``."""
    out = []
    p = wind_params
    if p is not None and p.gust_duration > 0.0 and (any(p.gust_force) or any(p.gust_moment)):
        out.append((p.gust_start, min(p.gust_start + p.gust_duration, end)))
    since: dict[str, float] = {}
    for ev in sorted(events, key=lambda e: (e.step, e.index)):
        if ev.model != plant or not ev.variable.startswith(("wind_force[", "wind_moment[")):
            continue
        if ev.variable in since:
            t0 = since.pop(ev.variable)
            if ev.time > t0:
                out.append((t0, ev.time))
        if ev.action != "reset" and ev.value:
            since[ev.variable] = ev.time
    out.extend((t0, end) for t0 in since.values() if end > t0)
    return sorted(set(out))


def run_fields(result: RunResult) -> dict[str, Any]:
    """How a run ended, the first fields of every summary: ``status``; ``reason`` (why an
    observer stopped it, or a slave's termination request); ``error`` (failed); ``stop_time``
    (s); ``steps``."""
    out: dict[str, Any] = {"status": result.status}
    if result.status == "crashed" or result.reason:
        out["reason"] = result.reason
    if result.status == "failed":
        out["error"] = str(result.error)
    out["stop_time"] = round(result.stop_time, 9)
    out["steps"] = result.steps
    return out


class Summary(Observer):
    """The figures of merit of a run, from every step; ``result`` after ``finish``.

    Fields: ``status`` (completed | crashed | failed), ``reason`` (crashed, or a slave's
    termination request), ``error`` (failed),
    ``stop_time`` (s), ``steps``; ``fault`` {onset s, rotor, severity} or null; ``detection``
    {time s, delay s, rotor}: the first time at or after the onset with detector.fault == 1 and
    detector.rotor != 0, or null; ``alarms``: [[t_on, t_off], ...] with detector.fault == 1
    (t_off null if still on at the end); ``tracking`` {rms, max, final, max_after_fault}, m:
    |plant.pos - trajectory.pos_ref| over the run, the final distance from plant.pos to the last
    waypoint, the largest error from the fault onset on (null without fault); ``altitude``
    {lowest, lowest_after_fault, loss_after_fault}, m: the lowest altitude (-plant.pos[3]) over
    the run and from the fault onset on, and how far below its altitude at the onset the vehicle
    went after it (0 if never below; null without fault); ``spin_rate``
    {final, mean_last_2s} of plant.omega[3], rad/s.
    """

    def __init__(self, fault: dict | None = None,
                 final_waypoint: Sequence[float] | None = None, *, plant: str = "plant",
                 trajectory: str = "trajectory", detector: str = "detector"):
        self.fault = fault
        self.final_waypoint = None if final_waypoint is None else tuple(final_waypoint)
        self.names = (plant, trajectory, detector)
        self.result: dict = {}

    def start(self, info: RunInfo) -> None:
        self.info = info
        plant, traj, det = self.names
        n = info.n_steps + 1
        self._n = 0

        def loc(names):
            where = [info.locate(x) for x in names]
            return None if any(w is None for w in where) else where

        self._pos = loc([f"{plant}.pos[{i}]" for i in (1, 2, 3)])
        self._ref = loc([f"{traj}.pos_ref[{i}]" for i in (1, 2, 3)])
        self._flags = loc([f"{det}.fault", f"{det}.rotor"])
        self._spin = loc([f"{plant}.omega[3]"])
        self._err = [0.0] * n if self._pos and self._ref else None
        self._alt = [0.0] * n if self._pos else None
        self._fault = [0] * n if self._flags else None
        self._rotor = [0] * n if self._flags else None
        self._omega = [0.0] * n if self._spin else None
        self._last_pos = None

    def observe(self, k: int, t: float, outputs: Sequence[list]) -> None:
        if self._pos:
            (s1, j1), (s2, j2), (s3, j3) = self._pos
            px, py, pz = outputs[s1][j1], outputs[s2][j2], outputs[s3][j3]
            self._last_pos = (px, py, pz)
            self._alt[k] = -pz
            if self._err is not None:
                (r1, i1), (r2, i2), (r3, i3) = self._ref
                ex = px - outputs[r1][i1]
                ey = py - outputs[r2][i2]
                ez = pz - outputs[r3][i3]
                self._err[k] = math.sqrt(ex * ex + ey * ey + ez * ez)
        if self._fault is not None:
            (a, b), (c, d) = self._flags
            self._fault[k] = outputs[a][b]
            self._rotor[k] = outputs[c][d]
        if self._omega is not None:
            (a, b), = self._spin
            self._omega[k] = outputs[a][b]
        self._n = k + 1
        return None

    def finish(self, result: RunResult) -> None:
        info = self.info
        t0, dt, n = info.start_time, info.step_size, self._n

        def time(k: int) -> float:
            # k dt carries binary round-off (3.0220000000000002); 1e-9 s is far below any step
            return round(t0 + k * dt, 9)

        out = run_fields(result)
        out["fault"] = self.fault
        onset_k = None
        if self.fault is not None:
            onset_k = max(0, round((self.fault["onset"] - t0) / dt))

        detection = None
        alarms: list[list] = []
        if self._fault is not None:
            fault, rotor = self._fault, self._rotor
            if onset_k is not None:
                for k in range(onset_k, n):
                    if fault[k] == 1 and rotor[k] != 0:
                        detection = {"time": time(k),
                                     "delay": round(time(k) - self.fault["onset"], 9),
                                     "rotor": int(rotor[k])}
                        break
            on = None
            for k in range(n):
                if fault[k] == 1 and on is None:
                    on = k
                elif fault[k] != 1 and on is not None:
                    alarms.append([time(on), time(k)])
                    on = None
            if on is not None:
                alarms.append([time(on), None])
        out["detection"] = detection
        out["alarms"] = alarms

        tracking = {"rms": None, "max": None, "final": None, "max_after_fault": None}
        if self._err is not None and n:
            err = self._err[:n]
            tracking["rms"] = math.sqrt(sum(e * e for e in err) / n)
            tracking["max"] = max(err)
            if onset_k is not None and onset_k < n:
                tracking["max_after_fault"] = max(err[onset_k:])
        if self._last_pos is not None and self.final_waypoint is not None:
            tracking["final"] = math.dist(self._last_pos, self.final_waypoint)
        out["tracking"] = tracking

        altitude = {"lowest": None, "lowest_after_fault": None, "loss_after_fault": None}
        if self._alt is not None and n:
            alt = self._alt[:n]
            altitude["lowest"] = min(alt)
            if onset_k is not None and onset_k < n:
                low = min(alt[onset_k:])
                altitude["lowest_after_fault"] = low
                altitude["loss_after_fault"] = max(0.0, alt[onset_k] - low)
        out["altitude"] = altitude

        spin = {"final": None, "mean_last_2s": None}
        if self._omega is not None and n:
            om = self._omega[:n]
            spin["final"] = om[-1]
            first = max(0, n - 1 - round(2.0 / dt))
            tail = om[first:]
            spin["mean_last_2s"] = sum(tail) / len(tail)
        out["spin_rate"] = spin
        self.result = finite_or_none(out)


def finite_or_none(value: Any) -> Any:
    """JSON has no NaN or infinity: replace them by None, recursively."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_or_none(v) for v in value]
    return value


def write_summary(summary: dict, path: str | Path) -> Path:
    """Write ``summary`` as indented JSON (strict: no NaN)."""
    path = Path(path)
    path.write_text(json.dumps(finite_or_none(summary), indent=2, allow_nan=False) + "\n",
                    encoding="utf-8")
    return path
