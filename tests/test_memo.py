"""The per-step-size memo of the components (components/memo.py): computed once per distinct
step size, bounded, and what it keeps is what computing afresh gives."""
from __future__ import annotations

from quadfdi.components.controller import Controller
from quadfdi.components.memo import StepMemo
from quadfdi.components.sensors import Sensors


def test_computed_once_per_step_size_and_bounded():
    calls = []
    memo = StepMemo()

    def compute(dt):
        calls.append(dt)
        return (dt, 2.0 * dt)

    assert memo.of(1e-3, compute) == (1e-3, 2e-3)
    assert memo.of(1e-3, compute) == (1e-3, 2e-3) and calls == [1e-3]
    for k in range(StepMemo.LIMIT + 5):
        memo.of(1e-3 + k * 1e-12, compute)
    assert len(memo) <= StepMemo.LIMIT


def test_the_clock_s_step_sizes_are_computed_once_each_and_as_afresh():
    """On the master's clock (t_k = k ns / 1e9) a 30 s flight at 1 ms hands 14 distinct step
    sizes, the size changing at 2 steps of 3; each component computes its constants 14 times,
    and they are the doubles a fresh computation gives."""
    sizes = [((k + 1) * 1_000_000) / 1e9 - (k * 1_000_000) / 1e9 for k in range(30000)]
    assert len(set(sizes)) == 14
    c, s = Controller(), Sensors()
    seen = []
    compute = c._constants_of
    c._constants_of = lambda dt: seen.append(dt) or compute(dt)
    for dt in sizes:
        assert c._step_constants(dt) == compute(dt)
        s._per_dt.of(dt, s._drift_factors)
    assert sorted(seen) == sorted(set(sizes)) and len(s._per_dt) == 14
