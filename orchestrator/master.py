"""The fixed-step co-simulation master (libcosim's ``fixed_step_algorithm``, in Python).

Time is libcosim's clock: an integer count of nanoseconds, t_k = (start + k dt) ns / 1e9, never a
running sum.

Algorithm of :meth:`Master.run`::

    setup(start, stop) on every slave
    enter initialization; repeat (at most max_init_passes):
        copy every connected output to its input; stop when no output changed
    exit initialization; observers see t_0
    for k = 0 .. N-1:
        the manipulator applies the scenario events of step k (:mod:`.manipulator`)
        Jacobi:       every slave does do_step(t_k, dt) from its inputs at t_k,
                      then every output is copied to its connected inputs
        Gauss-Seidel: in the given order each slave steps and its outputs are copied
                      at once, so later slaves step with values at t_k + dt
        (a copied value gets the standing override or bias of its input)
        observers see t_{k+1}; one may stop the run (status 'crashed', e.g. the vehicle is lost)

Multi-rate (``step_factors``: a slave steps every n base steps, the SSD's ``osp:StepSizeHint``;
Jacobi only), as libcosim's ``fixed_step_algorithm`` does it: at step k a slave with factor n
does do_step(t_k, t_{k+n} - t_k) when k % n == 0; after the step its outputs are read when
(k + 1) % n == 0 (until then observers see the values of its last completed step), and a
connection from a slave with factor n_s to one with n_d is copied when (k + 1) % lcm(n_s, n_d)
== 0: a slow slave's inputs are sampled on its own grid and held, its outputs are held for the
fast ones.

A slave raising an exception ends the run with status 'failed' and a :class:`SlaveError`
(slave, time, message); observers still get ``finish``. A slave that asks to end the simulation
(:class:`TerminationRequested`: an FMU's fmi2Discard with fmi2Terminated) ends it as 'completed',
with the request as ``reason``: at t_{k+1} when that slave completed the step first (its last
successful time is the step's end, as the Reference FMU Stair does: the other slaves finish the
step, outputs are copied and observed), else at t_k, the last communication point every slave
reached.

Values keep their FMI type from output to input (float, int, bool, str; an Enumeration as its
int): a connection must join an output and an input of the same type.

Per step the master only indexes precomputed lists: one ``get_all_outputs`` per slave, one
``set_inputs`` per (source, destination) pair of slaves, no name lookups. The master never
writes files; observers do.
"""
from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

from .errors import QuadfdiError, SlaveError, TerminationRequested
from .kernel import jacobi_kernel
from .manipulator import ScenarioManipulator
from .slaves.base import Slave

__all__ = ["JACOBI", "GAUSS_SEIDEL", "Observer", "RunInfo", "RunResult", "Master"]

JACOBI = "jacobi"
GAUSS_SEIDEL = "gauss-seidel"


@dataclass(frozen=True)
class RunInfo:
    """What observers are told before the run: slave and output names, step, size of the run."""

    slave_names: tuple[str, ...]
    output_names: tuple[tuple[str, ...], ...]
    output_types: tuple[tuple[str, ...], ...]
    step_size: float
    start_time: float
    n_steps: int

    def locate(self, qualified: str) -> tuple[int, int] | None:
        """``(slave index, output index)`` of ``"slave.output"``, or None if there is none."""
        slave, _, output = qualified.partition(".")
        try:
            s = self.slave_names.index(slave)
            return s, self.output_names[s].index(output)
        except ValueError:
            return None

    def step_time(self, k: int) -> float:
        """The time of step ``k`` on the master's clock (libcosim's: whole nanoseconds,
        ``(t0 + k step) ns / 1e9``), s; ``step_time(n_steps)`` is a completed run's stop time.
        The master's loop writes the same expression inline (its hot path)."""
        return (round(self.start_time * 1e9) + k * round(self.step_size * 1e9)) / 1e9

    def qualified_names(self) -> list[str]:
        """Every output as ``slave.output``, slave by slave, in output order."""
        return [f"{s}.{o}" for s, outs in zip(self.slave_names, self.output_names) for o in outs]


@dataclass
class RunResult:
    """How a run ended: status 'completed' | 'crashed' | 'failed', steps done, last time (s)."""

    status: str
    steps: int
    stop_time: float
    # why an observer stopped the run (status 'crashed'), or a slave's termination request
    # (status 'completed' before the last step)
    reason: str | None = None
    error: SlaveError | None = None  # status 'failed'
    wall_time: float = 0.0  # s, initialization and stepping


class Observer:
    """Base of observers; every method is optional.

    Call order: ``start(info)`` once before initialization, ``observe(k, t, outputs)`` at t_0
    after initialization and after every step (t = t_k, s), ``finish(result)`` once at the end,
    also after a failure. ``outputs[s]`` is slave s's list of outputs in ``info.output_names[s]``
    order; the inner lists are never changed afterwards (an observer may keep them), the outer
    list is. ``observe`` returns None, or a reason (str) to stop the run as 'crashed'.
    """

    def start(self, info: RunInfo) -> None:
        pass

    def observe(self, k: int, t: float, outputs: Sequence[list]) -> str | None:
        return None

    def finish(self, result: RunResult) -> None:
        pass


class Master:
    """Fixed-step master over ``slaves`` wired by ``connections``.

    ``connections`` are (start_element, start_connector, end_element, end_connector) tuples from
    an output to an input (:class:`.ssd.Connection`). ``method`` is ``"jacobi"`` (default) or
    ``"gauss-seidel"`` with ``order`` (slave names, each once; default the slaves' order).
    ``step_factors`` maps a slave's name to the number of base steps its own step spans (an
    integer >= 1; default 1 for every slave; > 1 needs Jacobi).
    """

    def __init__(self, slaves: Sequence[Slave], connections: Iterable[Sequence[str]],
                 step_size: float, *, start_time: float = 0.0, method: str = JACOBI,
                 order: Sequence[str] | None = None, max_init_passes: int = 10,
                 step_factors: Mapping[str, int] | None = None):
        if not step_size > 0.0:
            raise ValueError(f"step_size = {step_size!r} is not allowed: a number > 0, s")
        self.slaves = list(slaves)
        self.step_size = float(step_size)
        self.start_time = float(start_time)
        self.max_init_passes = max_init_passes
        self._failing = ""  # the slave being called during initialization, for errors
        names = [s.name for s in self.slaves]
        if len(set(names)) != len(names):
            raise ValueError(f"slave names {names} are not allowed: each name once")
        self._index = {n: i for i, n in enumerate(names)}
        if method not in (JACOBI, GAUSS_SEIDEL):
            raise ValueError(f"method = {method!r} is not allowed: {JACOBI!r} | {GAUSS_SEIDEL!r}")
        self.method = method
        if order is None:
            order = names
        if sorted(order) != sorted(names):
            raise ValueError(f"order = {list(order)} is not allowed: every slave once, of {names}")
        self.order = [self._index[n] for n in order]
        self.factors = [1] * len(names)
        for name, n in (step_factors or {}).items():
            if name not in self._index:
                raise ValueError(f"step_factors: {name!r} is not allowed: a slave of {names}")
            if isinstance(n, bool) or not isinstance(n, int) or n < 1:
                raise ValueError(f"step_factors[{name!r}] = {n!r} is not allowed: an integer "
                                 ">= 1 (base steps per step of that slave)")
            self.factors[self._index[name]] = n
        if method != JACOBI and max(self.factors) > 1:
            raise ValueError(f"method = {method!r} with step factors {dict(step_factors)} is "
                             f"not allowed: a multi-rate system runs with {JACOBI!r}")
        self._wire(connections)

    def _slave(self, name: str) -> int:
        try:
            return self._index[name]
        except KeyError:
            raise QuadfdiError(f"no slave named {name!r}; slaves: "
                               f"{', '.join(self._index)}") from None

    def _wire(self, connections: Iterable[Sequence[str]]) -> None:
        groups: dict[tuple[int, int], tuple[list[int], list[int]]] = {}
        self._source: dict[tuple[int, int], tuple[int, int]] = {}  # (d, i) -> (s, j)
        for se, sc, ee, ec in connections:
            s, d = self._slave(se), self._slave(ee)
            try:
                j = self.slaves[s].output_names.index(sc)
            except ValueError:
                raise QuadfdiError(f"connection {se}.{sc} -> {ee}.{ec}: {se} has no output "
                                   f"{sc!r}") from None
            try:
                i = self.slaves[d].input_names.index(ec)
            except ValueError:
                raise QuadfdiError(f"connection {se}.{sc} -> {ee}.{ec}: {ee} has no input "
                                   f"{ec!r}") from None
            if (d, i) in self._source:
                raise QuadfdiError(f"connection {se}.{sc} -> {ee}.{ec}: the input is already fed")
            ot = self.slaves[s].output_types[j]
            it = self.slaves[d].input_types[i]
            if ot != it:
                raise QuadfdiError(f"connection {se}.{sc} -> {ee}.{ec}: {ot} output to {it} "
                                   "input (a connection joins variables of one type)")
            self._source[(d, i)] = (s, j)
            pos, dst = groups.setdefault((s, d), ([], []))
            pos.append(j)
            dst.append(i)
        # (source slave, destination slave, output positions, input indices)
        self._groups = [(s, d, tuple(p), list(i)) for (s, d), (p, i) in groups.items()]

    # -- run ---------------------------------------------------------------------------------
    def run(self, n_steps: int, events: Iterable[Any] = (),
            observers: Sequence[Observer] = ()) -> RunResult:
        """Run ``n_steps`` steps from ``start_time``; ``events`` have ``step``, ``model``,
        ``variable``, ``action``, ``value`` (:class:`.scenario.Event`) and are applied by a
        :class:`.manipulator.ScenarioManipulator`."""
        if n_steps < 0:
            raise ValueError(f"n_steps = {n_steps!r} is not allowed: an integer >= 0")
        wall0 = _time.perf_counter()
        slaves = self.slaves
        dt, t0 = self.step_size, self.start_time
        manipulator = ScenarioManipulator(events)
        manipulator.attach(slaves, self._index, self._source)
        info = RunInfo(tuple(s.name for s in slaves), tuple(s.output_names for s in slaves),
                       tuple(s.output_types for s in slaves), dt, t0, n_steps)
        for ob in observers:
            ob.start(info)
        result = None
        try:
            outs = self._initialize(t0, t0 + n_steps * dt)
        except Exception as e:  # noqa: BLE001 - any slave failure ends the run as 'failed'
            err = e if isinstance(e, SlaveError) else SlaveError(self._failing, t0, _text(e))
            result = RunResult("failed", 0, t0, error=err)
        if result is None:
            result = self._loop(n_steps, manipulator, outs, observers)
        self._terminate()
        result.wall_time = _time.perf_counter() - wall0
        for ob in observers:
            ob.finish(result)
        return result

    def _initialize(self, start: float, stop: float) -> list:
        slaves = self.slaves
        for s in slaves:
            self._failing = s.name
            s.setup(start, stop)
        for s in slaves:
            self._failing = s.name
            s.enter_initialization()
        outs = [s.get_all_outputs() for s in slaves]
        for _ in range(self.max_init_passes):
            for src, d, pos, dst in self._groups:
                self._failing = slaves[d].name
                o = outs[src]
                slaves[d].set_inputs(dst, [o[p] for p in pos])
            new = []
            for s in slaves:
                self._failing = s.name
                new.append(s.get_all_outputs())
            if new == outs:
                break
            outs = new
        for s in slaves:
            self._failing = s.name
            s.exit_initialization()
        return [s.get_all_outputs() for s in slaves]

    def _terminate(self) -> None:
        for s in self.slaves:
            try:
                s.terminate()
            except Exception:  # noqa: BLE001 - terminate must not hide the run's own result
                pass

    def _schedule(self, steppers: list, getters: list, setters: list) -> tuple[int, list]:
        """Jacobi's work per step: ``(cycle, phases)``, the phase of step k being
        ``phases[k % cycle]`` = (who steps: (index, do_step, factor); whose outputs are read:
        (index, get_all_outputs); the batches copied: (destination, [(source, output)], input
        indices, set_inputs)). Single-rate the cycle is 1: every slave steps, every output is
        read, one batch per destination. Multi-rate (see the module docstring) a slave with
        factor n steps when k % n == 0, is read when (k + 1) % n == 0, and a connection is
        copied when (k + 1) % lcm(n_s, n_d) == 0; the cycle is the lcm of the factors."""
        fac = self.factors
        batches: dict[tuple[int, int], tuple[list, list]] = {}
        for s, d, pos, dst in self._groups:  # one batch per (transfer period, destination)
            pairs, idx = batches.setdefault((math.lcm(fac[s], fac[d]), d), ([], []))
            pairs.extend((s, p) for p in pos)
            idx.extend(dst)
        transfers = [(period, d, pairs, idx, setters[d])
                     for (period, d), (pairs, idx) in sorted(batches.items())]
        cycle = math.lcm(*fac)
        everyone = range(len(self.slaves))
        phases = [([(who, steppers[who], fac[who]) for who in everyone if r % fac[who] == 0],
                   [(who, getters[who]) for who in everyone if (r + 1) % fac[who] == 0],
                   [tr[1:] for tr in transfers if (r + 1) % tr[0] == 0])
                  for r in range(cycle)]
        return cycle, phases

    def _loop(self, n_steps: int, manipulator: ScenarioManipulator, outs: list,
              observers: Sequence[Observer]) -> RunResult:
        slaves = self.slaves
        dt, t0 = self.step_size, self.start_time
        steppers = [s.do_step for s in slaves]
        getters = [s.get_all_outputs for s in slaves]
        setters = [s.set_inputs for s in slaves]
        mods = manipulator.mods  # per slave: input index -> (is_override, value)
        modified = manipulator.modified
        seidel = self.method == GAUSS_SEIDEL
        if seidel:
            by_source: list[list] = [[] for _ in slaves]
            for s, d, pos, dst in self._groups:
                by_source[s].append((s, d, pos, dst, setters[d]))
            sequence = [(who, steppers[who], getters[who], by_source[who]) for who in self.order]
        else:
            cycle, phases = self._schedule(steppers, getters, setters)
        # single-rate Jacobi over FMUs: the same FMI calls made in C (.kernel), while no
        # override or bias stands on a connected input (one on an input nothing feeds is the
        # slave's own value, set by the manipulator)
        kernel = jacobi_kernel(slaves, *phases[0]) if not seidel and cycle == 1 else None
        wired = [set() for _ in slaves]
        for _, d, _, dst in self._groups:
            wired[d].update(dst)

        def standing():
            """Per slave its modifiers when one stands on a connected input (else None), and
            the kernel when none does."""
            held = [m if any(i in wired[d] for i in m) else None for d, m in enumerate(mods)]
            return held, None if any(h is not None for h in held) else kernel

        held, fast = standing()
        observe = [ob.observe for ob in observers]
        for f in observe:
            reason = f(0, t0, outs)
            if reason:
                return RunResult("crashed", 0, t0, reason=reason)
        next_ev = manipulator.next_step
        who = 0
        # libcosim's clock: an integer count of nanoseconds, t_k = (t0 + k step) ns / 1e9 and each
        # step t_{k+1} - t_k (a slave with factor n: t_{k+n} - t_k), so both masters hand the
        # FMUs the very same doubles
        ns, t0_ns = round(dt * 1e9), round(t0 * 1e9)
        t_next = t0_ns / 1e9
        stop = None  # a termination request by a slave that completed the step
        for k in range(n_steps):
            t = t_next
            t_next = (t0_ns + (k + 1) * ns) / 1e9
            try:
                if k == next_ev:
                    if kernel is not None:  # the slaves name the last step in their messages
                        kernel.set_time((t0_ns + (k - 1) * ns) / 1e9 if k else None)
                    try:
                        manipulator.step_commencing(k, outs)
                    finally:
                        who = manipulator.last
                    next_ev = manipulator.next_step
                    held, fast = standing()
                if seidel:
                    h = t_next - t
                    for who, step, get, out_groups in sequence:
                        try:
                            step(t, h)
                        except TerminationRequested as e:
                            if not e.step_completed:
                                raise
                            stop = stop or e
                        outs[who] = get()
                        for src, who, pos, dst, setter in out_groups:
                            o = outs[src]
                            vals = [o[p] for p in pos]
                            m = held[who]
                            if m:
                                vals = modified(m, dst, vals)
                            setter(dst, vals)
                elif fast is not None and (stopped := fast.step(t, t_next - t, outs)) is None:
                    pass  # stepped, read and copied in C
                else:
                    stepping, reading, copying = phases[k % cycle]
                    if fast is not None:  # the kernel stopped: raise what the slave would
                        fast.set_time(t)
                        try:
                            fast.failed(stopped, t, t_next - t)
                        except TerminationRequested as e:
                            if not e.step_completed:
                                raise
                            stop = stop or e  # finished below, after the slave that asked
                            stepping = stepping[stopped[1] + 1:]
                    for who, step, n in stepping:
                        try:
                            step(t, (t_next if n == 1 else (t0_ns + (k + n) * ns) / 1e9) - t)
                        except TerminationRequested as e:
                            if not e.step_completed:
                                raise
                            stop = stop or e
                    for who, get in reading:
                        outs[who] = get()
                    # one set_inputs per destination (and transfer period): a batch each
                    for who, pairs, dst, setter in copying:
                        vals = [outs[src][p] for src, p in pairs]
                        m = held[who]
                        if m:
                            vals = modified(m, dst, vals)
                        setter(dst, vals)
            except TerminationRequested as e:
                return RunResult("completed", k, t, reason=str(e))
            except Exception as e:  # noqa: BLE001 - any slave failure ends the run as 'failed'
                err = e if isinstance(e, SlaveError) else SlaveError(slaves[who].name, t, _text(e))
                return RunResult("failed", k, t, error=err)
            k1 = k + 1
            for f in observe:
                reason = f(k1, t_next, outs)
                if reason:
                    return RunResult("crashed", k1, t_next, reason=reason)
            if stop is not None:
                return RunResult("completed", k1, t_next, reason=str(stop))
        return RunResult("completed", n_steps, (t0_ns + n_steps * ns) / 1e9)


def _text(e: BaseException) -> str:
    return f"{type(e).__name__}: {e}"
