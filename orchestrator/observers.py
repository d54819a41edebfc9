"""Observers of a run: the recorder, the stop condition, the summary, and their file writers.

* :class:`Recorder` keeps outputs (all, or a chosen list of ``slave.output`` names) every
  ``output_interval`` steps in preallocated lists; :func:`write_csv` writes them as
  ``results.csv`` (``time`` then ``slave.output`` columns).
* :class:`VehicleLost` stops the run when the plant tilts past 90 deg, goes below the ground
  (``pos[3] > 0``: NED, ground at z = 0) or its state stops being finite.
* :class:`Summary` computes ``summary.json`` (fields in its docstring) from every step.

Plots are in :mod:`.plots`. Observers read the elements by their SSD names ``plant``,
``trajectory``, ``detector`` (constructor arguments) and do nothing for those that are absent.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Iterable, Sequence

from .master import Observer, RunInfo, RunResult

__all__ = ["Progress", "Recorder", "VehicleLost", "Summary", "write_csv", "write_summary",
           "fault_of", "fault_intervals", "gust_intervals", "STATE_OUTPUTS"]

#: the plant outputs that form the measured state (eq. 31): Euler angles, position, their rates
STATE_OUTPUTS = tuple(f"{b}[{i}]" for b in ("eta", "pos", "eta_dot", "vel") for i in (1, 2, 3))


class Recorder(Observer):
    """Outputs every ``output_interval`` steps (and at the last observed step).

    ``variables``: ``slave.output`` names to keep (default every output of every slave); a name
    that the run does not have raises ``KeyError`` at start.
    """

    def __init__(self, variables: Sequence[str] | None = None, output_interval: int = 1):
        if not isinstance(output_interval, int) or output_interval < 1:
            raise ValueError(f"output_interval = {output_interval!r} is not allowed: "
                             "an integer >= 1")
        self.variables = None if variables is None else list(variables)
        self.interval = output_interval
        self.names: list[str] = []
        self.types: list[str] = []
        self._n = 0
        self._ks: list[int] = []
        self._last_k = -1
        self._last: list | None = None

    def start(self, info: RunInfo) -> None:
        self.info = info
        rows = info.n_steps // self.interval + 2
        self._ks = [0] * rows
        self._n = 0
        if self.variables is None:
            self._sel = None
            self.names = info.qualified_names()
            self.types = [t for ts in info.output_types for t in ts]
            self._rows = [[None] * rows for _ in info.slave_names]
        else:
            sel = []
            for name in self.variables:
                where = info.locate(name)
                if where is None:
                    raise KeyError(f"recorder: no output {name!r} in this run")
                sel.append(where)
            self._sel = sel
            self.names = list(self.variables)
            self.types = [info.output_types[s][j] for s, j in sel]
            self._rows = [None] * rows

    def observe(self, k: int, t: float, outputs: Sequence[list]) -> None:
        self._last_k = k
        if k % self.interval:
            self._last = list(outputs)
            return None
        self._last = None
        self._store(k, outputs)
        return None

    def _store(self, k: int, outputs: Sequence[list]) -> None:
        r = self._n
        self._ks[r] = k
        if self._sel is None:
            for s, rows in enumerate(self._rows):
                rows[r] = outputs[s]
        else:
            self._rows[r] = [outputs[s][j] for s, j in self._sel]
        self._n = r + 1

    def finish(self, result: RunResult) -> None:
        if self._last is not None:  # the run ended between two recorded steps
            self._store(self._last_k, self._last)
            self._last = None

    def __len__(self) -> int:
        return self._n

    @property
    def times(self) -> list[float]:
        """Recorded times, s (start + k dt, rounded to 1e-9 s)."""
        t0, dt = self.info.start_time, self.info.step_size
        # k dt carries binary round-off (3.0220000000000002); 1e-9 s is far below any step
        return [round(t0 + k * dt, 9) for k in self._ks[:self._n]]

    def column(self, name: str) -> list | None:
        """The recorded values of ``slave.output``, or None if it was not recorded."""
        if name not in self.names:
            return None
        n = self._n
        if self._sel is None:
            s, j = self.info.locate(name)
            return [row[j] for row in self._rows[s][:n]]
        c = self.names.index(name)
        return [row[c] for row in self._rows[:n]]

    def rows(self) -> Iterable[list]:
        """Each recorded row: time, then the values in ``names`` order."""
        times = self.times
        if self._sel is None:
            for r in range(self._n):
                row = [times[r]]
                for rows in self._rows:
                    row.extend(rows[r])
                yield row
        else:
            for r in range(self._n):
                yield [times[r], *self._rows[r]]


class Progress(Observer):
    """A one-line progress bar on a terminal stream (stderr), redrawn every ``every`` steps."""

    def __init__(self, stream=None, every: int = 250, width: int = 30):
        import sys

        self.stream = stream or sys.stderr
        self.every = every
        self.width = width

    def start(self, info) -> None:
        self.n = max(1, info.n_steps)
        self.t_end = info.start_time + info.n_steps * info.step_size
        self._draw(0, info.start_time)

    def _draw(self, k: int, t: float) -> None:
        done = int(self.width * k / self.n)
        bar = "#" * done + "." * (self.width - done)
        self.stream.write(f"\r[{bar}] {100 * k / self.n:5.1f} %  t = {t:7.3f} / {self.t_end:g} s")
        self.stream.flush()

    def observe(self, k, t, outputs):
        if k % self.every == 0:
            self._draw(k, t)
        return None

    def finish(self, result) -> None:
        self._draw(result.steps, result.stop_time)
        self.stream.write("\n")
        self.stream.flush()


def write_csv(recorder: Recorder, path: str | Path) -> Path:
    """Write the recording as CSV: a ``time`` column (s) then one column per ``slave.output``;
    Integer outputs as integers, reals with full precision."""
    path = Path(path)
    ints = [n + 1 for n, t in enumerate(recorder.types) if t == "Integer"]
    with path.open("w", encoding="utf-8", newline="") as f:
        f.write(",".join(["time", *recorder.names]) + "\n")
        for row in recorder.rows():
            for c in ints:
                row[c] = int(row[c])
            f.write(",".join(map(repr, row)) + "\n")
    return path


class VehicleLost(Observer):
    """Stop condition: the plant tilted past ``max_tilt`` (rad, default 90 deg), went below
    ``ground_z`` (m, NED: pos[3] > ground_z) or has a non-finite state."""

    def __init__(self, plant: str = "plant", ground_z: float = 0.0,
                 max_tilt: float = math.pi / 2):
        self.plant = plant
        self.ground_z = ground_z
        self.cos_max = math.cos(max_tilt)
        self._s = None

    def start(self, info: RunInfo) -> None:
        self._s = None
        if self.plant not in info.slave_names:
            return
        where = [info.locate(f"{self.plant}.{n}") for n in STATE_OUTPUTS]
        if any(w is None for w in where):
            return
        self._s = where[0][0]
        self._state = [j for _, j in where]
        self._phi, self._theta, self._z = self._state[0], self._state[1], self._state[5]

    def observe(self, k: int, t: float, outputs: Sequence[list]) -> str | None:
        if self._s is None:
            return None
        o = outputs[self._s]
        total = 0.0
        for j in self._state:
            total += o[j]
        if not math.isfinite(total):
            return f"non-finite plant state at t = {t:.6g} s"
        if o[self._z] > self.ground_z:
            return f"below ground at t = {t:.6g} s ({self.plant}.pos[3] = {o[self._z]:.4g} m > " \
                   f"{self.ground_z:g} m)"
        phi, theta = o[self._phi], o[self._theta]
        if math.cos(phi) * math.cos(theta) < self.cos_max:
            tilt = math.degrees(math.acos(max(-1.0, min(1.0, math.cos(phi) * math.cos(theta)))))
            return f"tilt {tilt:.1f} deg past the limit at t = {t:.6g} s"
        return None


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


class Summary(Observer):
    """The figures of merit of a run, from every step; ``result`` after ``finish``.

    Fields: ``status`` (completed | crashed | failed), ``reason`` (crashed), ``error`` (failed),
    ``stop_time`` (s), ``steps``; ``fault`` {onset s, rotor, severity} or null; ``detection``
    {time s, delay s, rotor}: the first time at or after the onset with detector.fault == 1 and
    detector.rotor != 0, or null; ``alarms``: [[t_on, t_off], ...] with detector.fault == 1
    (t_off null if still on at the end); ``tracking`` {rms, max, final, max_after_fault}, m:
    |plant.pos - trajectory.pos_ref| over the run, the final distance from plant.pos to the last
    waypoint, the largest error from the fault onset on (null without fault); ``spin_rate``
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
        self._fault = [0] * n if self._flags else None
        self._rotor = [0] * n if self._flags else None
        self._omega = [0.0] * n if self._spin else None
        self._last_pos = None

    def observe(self, k: int, t: float, outputs: Sequence[list]) -> None:
        if self._pos:
            (s1, j1), (s2, j2), (s3, j3) = self._pos
            px, py, pz = outputs[s1][j1], outputs[s2][j2], outputs[s3][j3]
            self._last_pos = (px, py, pz)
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

        out: dict[str, Any] = {"status": result.status}
        if result.status == "crashed":
            out["reason"] = result.reason
        if result.status == "failed":
            out["error"] = str(result.error)
        out["stop_time"] = round(result.stop_time, 9)
        out["steps"] = result.steps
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

        spin = {"final": None, "mean_last_2s": None}
        if self._omega is not None and n:
            om = self._omega[:n]
            spin["final"] = om[-1]
            first = max(0, n - 1 - round(2.0 / dt))
            tail = om[first:]
            spin["mean_last_2s"] = sum(tail) / len(tail)
        out["spin_rate"] = spin
        self.result = _finite_or_none(out)


def _finite_or_none(value: Any) -> Any:
    """JSON has no NaN or infinity: replace them by None, recursively."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_none(v) for v in value]
    return value


def write_summary(summary: dict, path: str | Path) -> Path:
    """Write ``summary`` as indented JSON (strict: no NaN)."""
    path = Path(path)
    path.write_text(json.dumps(_finite_or_none(summary), indent=2, allow_nan=False) + "\n",
                    encoding="utf-8")
    return path
