"""The components' compiled twins (components/_native.c, components/compiled.py) against their
Python references: the very same doubles, bit for bit, on random inputs, on every branch of the
motor models and the integration, on a whole closed-loop flight, and the same refusals."""
from __future__ import annotations

import dataclasses
import os
import random
import shutil
import struct

import pytest

from quadfdi.components import compiled
from quadfdi.components import plant as P
from quadfdi.components.detector import DEFAULT_DETECTOR, IN as DIN, FaultDetector
from quadfdi.components.plant import HUMMINGBIRD, Plant, advance

TWINS = compiled.twins
pytestmark = pytest.mark.skipif(TWINS is None and not shutil.which("cc"),
                                reason="no C compiler: the package was built without its "
                                "compiled twins")


def _bits(values) -> list[bytes]:
    return [struct.pack("<d", v) for v in values]


def test_the_compiled_twins_were_built():
    """Where a C compiler is, the installation built them and the plant steps with them
    (unless ``QUADFDI_NATIVE=0``)."""
    assert TWINS is not None
    assert compiled.NATIVE == (os.environ.get("QUADFDI_NATIVE", "1") != "0")


AIRFRAMES = {
    "default": HUMMINGBIRD,
    "no lag": dataclasses.replace(HUMMINGBIRD, tau_up=0.0, tau_down=0.0),
    "lag rising only": dataclasses.replace(HUMMINGBIRD, tau_down=0.0),
    "3 substeps": dataclasses.replace(HUMMINGBIRD, n_substeps=3),
}


@pytest.mark.parametrize("name", list(AIRFRAMES))
def test_advance_compiled_is_the_python_bit_for_bit(name):
    """Random states (tilts to 80 deg, fast spins), motor thrusts, commands beyond both limits,
    damage below 0, between and above 1, -0.0 and wind; three step sizes."""
    plant = Plant(AIRFRAMES[name])
    rng = random.Random(name)
    for _ in range(3000):
        s = ([rng.uniform(-1.4, 1.4) for _ in range(3)] + [rng.uniform(-5, 5) for _ in range(3)]
             + [rng.uniform(-30, 30) for _ in range(6)])
        f = [rng.choice([0.0, rng.uniform(0, 6.0)]) for _ in range(4)]
        u = ([rng.choice([-0.0, -1.0, 7.0, rng.uniform(0, 6)]) for _ in range(4)]
             + [rng.choice([0.0, 1.0, -0.0, rng.uniform(-0.2, 1.2)]) for _ in range(4)]
             + [rng.uniform(-3, 3) for _ in range(6)])
        dt = rng.choice([0.001, 0.002, 0.01])
        want_s, want_f = advance(s, f, u, dt, plant.c)
        got_s, got_f = TWINS.plant_advance(s, f, u, dt, plant._flat, P._OFFSETS)
        assert _bits(got_s + got_f) == _bits(want_s + want_f), (s, f, u, dt)


def test_advance_compiled_refuses_what_the_python_refuses():
    plant = Plant()
    u = [1.0] * 4 + [0.0] * 10
    with pytest.raises(ValueError, match="math domain error"):  # a negative motor thrust
        advance(plant.x, [-1.0, 1.0, 1.0, 1.0], u, 0.001, plant.c)
    with pytest.raises(ValueError, match="math domain error"):
        TWINS.plant_advance(plant.x, [-1.0, 1.0, 1.0, 1.0], u, 0.001, plant._flat, P._OFFSETS)
    with pytest.raises(TypeError):
        TWINS.plant_advance(plant.x, plant.f, u, 0.001, plant._flat[:-1] + ("x",), P._OFFSETS)
    with pytest.raises(ValueError, match="plant_advance: u has fewer than"):
        TWINS.plant_advance(plant.x, plant.f, u[:10], 0.001, plant._flat, P._OFFSETS)


def test_a_flight_is_the_same_with_and_without_the_compiled_twins(monkeypatch):
    """The closed loop of every component, in-process, through the loss of rotor 2 at 3 s
    (3.3 s at 1 ms): every output of every step has the same bits with the components stepping
    their Python."""
    from quadfdi.orchestrator.observers import Recorder
    from quadfdi.orchestrator.paths import SCENARIO_DIR
    from quadfdi.orchestrator.run import build_master
    from quadfdi.orchestrator.scenario import load_scenario

    scenario = load_scenario(SCENARIO_DIR / "square_rotor2_loss.json")
    tables = []
    for native in (True, False):
        monkeypatch.setattr(compiled, "NATIVE", native)
        rec = Recorder()
        build_master(scenario, "jacobi", None, "inprocess", None).run(3300, scenario.events,
                                                                      [rec])
        tables.append([_bits(c.tolist()) for c in rec.columns()])
    assert len(tables[0][0]) == 3301 and tables[0] == tables[1]


DETECTORS = {
    "default": DEFAULT_DETECTOR,
    "no motor lag, no delay": dataclasses.replace(DEFAULT_DETECTOR, tau_up=0.0, tau_down=0.0,
                                                  measurement_delay=0),
    "translation weighted": dataclasses.replace(DEFAULT_DETECTOR, w_translation=0.5),
}


@pytest.mark.parametrize("name", list(DETECTORS))
def test_detector_observe_compiled_is_the_python_bit_for_bit(name, monkeypatch):
    """A detector fed random measurements and commands (beyond both thrust limits) steps its
    Python; before each step the compiled observers are handed the same state and inputs, and
    the model thrust, both observers' estimates and the loss estimates agree to the bit. (The
    square in eq. 42's normalization is libm's pow, as in Python, not a product: the two differ
    in the last bit for some thrusts.)"""
    monkeypatch.setattr(compiled, "NATIVE", False)
    d = FaultDetector(DETECTORS[name])
    rng = random.Random(name)
    d.reset()
    moved = False
    for k in range(2500):
        u = list(d.u)
        for i in range(12):
            u[i] = rng.gauss(0.0, 0.3 if i < 6 else 1.0)
        for i in range(DIN.thrust_cmd, DIN.thrust_cmd + 4):
            u[i] = rng.uniform(-0.5, 6.5)
        d.u = u
        cmds = list(d._cmds[0]) if d._cmds else u[DIN.thrust_cmd:DIN.thrust_cmd + 4]
        got = None if d._dt is None else TWINS.detector_observe(
            u[:12], cmds, d.F, d.alpha, d.xh1, d.xh2, 0.001, d._flat, d._L_flat, d._Xi_flat)
        r = [a - b for a, b in zip(u[:12], d.xh1)]
        d.step(k * 0.001, 0.001)
        if got is not None:
            assert _bits(got[0] + got[1] + got[2] + got[3] + got[4]) == \
                _bits(d.F + r + d.xh1 + d.xh2 + d.alpha), k
        moved = moved or any(0.0 < a < 1.0 for a in d.alpha)
    assert moved  # the estimates were inside (0, 1), not only at the projection's ends


def test_detector_observe_refuses_a_table_it_cannot_read():
    d = FaultDetector()
    x = [0.0] * 12
    with pytest.raises(ValueError, match="detector_observe: L: not a table"):
        TWINS.detector_observe(x, [1.0] * 4, d.F, d.alpha, x, x, 0.001, d._flat, (1.0, 13.0),
                               d._Xi_flat)
    with pytest.raises(ValueError, match="detector_observe: constants has fewer than 33"):
        TWINS.detector_observe(x, [1.0] * 4, d.F, d.alpha, x, x, 0.001, d._flat[:5],
                               d._L_flat, d._Xi_flat)


def test_the_compiled_gaussian_draws_are_this_interpreters():
    """CPython's random.gauss written out in C: the same draws and generator state as the
    running interpreter's (compiled.py checks it at import; the sensors use the twin only
    then)."""
    assert compiled.GAUSS_AGREES
    mine, theirs = random.Random(7), random.Random(7)
    draws = [(TWINS.gauss(mine), theirs.gauss(0.0, 1.0)) for _ in range(1001)]
    assert _bits([a for a, _ in draws]) == _bits([b for _, b in draws])
    assert mine.getstate() == theirs.getstate()


@pytest.mark.parametrize("profile", ["mocap", "outdoor", "drift and latency"])
def test_sensors_step_compiled_is_the_python_bit_for_bit(profile, monkeypatch):
    """Two sensor components with the same parameters and seed, one stepping its Python and
    one its twin, fed the same random truth: every measurement, drift, latency buffer and
    generator state agree at every step (channels with and without noise, drift, latency)."""
    from quadfdi.components.sensors import MOCAP, OUTDOOR, Sensors

    drifting = dataclasses.replace(
        OUTDOOR, latency=2, latency_pos=(0, 3, 1), seed=5, scale=2.0, bias_pos=(0.1, -0.2, 0.0),
        drift_sigma_eta=(0.01, 0.0, 0.02), drift_sigma_vel=(0.1, 0.1, 0.1),
        drift_tau_eta=(1.0, 1.0, 0.5), drift_tau_vel=(2.0, 2.0, 2.0),
        sigma_pos=(0.0, 0.01, 0.0))
    params = {"mocap": MOCAP, "outdoor": OUTDOOR, "drift and latency": drifting}[profile]
    twin, python = Sensors(params), Sensors(params)
    rng = random.Random(profile)
    for k in range(2000):
        truth = [rng.uniform(-2.0, 2.0) for _ in range(12)]
        for s in (twin, python):
            s.u[:12] = truth
        monkeypatch.setattr(compiled, "NATIVE", True)
        twin.step(k * 0.001, 0.001)
        monkeypatch.setattr(compiled, "NATIVE", False)
        python.step(k * 0.001, 0.001)
        assert _bits(twin.y + twin.drift) == _bits(python.y + python.drift), k
    assert twin.get_state() == python.get_state()
    if profile == "drift and latency":
        assert any(twin.drift) and twin._latency[4] == 5


@pytest.mark.parametrize("name", list(DETECTORS))
def test_a_detector_stepping_its_twins_is_the_python_bit_for_bit(name, monkeypatch):
    """Two detectors fed the same random measurements and commands, one stepping its compiled
    observers and windows and one its Python: every output (residues, bounds, estimates and
    their averages, flags, decision, rotor) and the whole state, windows included, agree at
    every step; the decision is taken on the way (Table 1, isolation, a clear)."""
    twin, python = FaultDetector(DETECTORS[name]), FaultDetector(DETECTORS[name])
    rng = random.Random(f"two {name}")
    decided = set()
    for k in range(3000):
        u = list(twin.u)
        for i in range(12):
            u[i] = rng.gauss(0.0, 0.05 if k % 1000 < 700 else 0.6)
        for i in range(DIN.thrust_cmd, DIN.thrust_cmd + 4):
            u[i] = rng.uniform(1.0, 2.5) if k % 1000 < 700 else rng.uniform(-0.5, 6.5)
        twin.u, python.u = list(u), list(u)
        monkeypatch.setattr(compiled, "NATIVE", True)
        twin.step(k * 0.001, 0.001)
        monkeypatch.setattr(compiled, "NATIVE", False)
        python.step(k * 0.001, 0.001)
        assert _bits(twin.y) == _bits(python.y), k
        decided.add((twin.y[-2], twin.y[-1] != 0))
    assert twin.get_state() == python.get_state()
    assert (1, True) in decided and (0, False) in decided
