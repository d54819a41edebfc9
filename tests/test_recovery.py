"""Recovery without falling (the recovery issue): a total loss of any rotor in a hover 1 m above
the ground costs at most 0.3 m of altitude, 0.5 m of position error, and ends within 0.1 m of the
hover point; in-process for every rotor, through the FMUs for one (the engines agree bit for bit
elsewhere, tests/test_engine_equivalence.py)."""
import pytest

from quadfdi.orchestrator.paper_cases import SCENARIOS, run_cases

pytestmark = pytest.mark.slow

HOVER_1M = tuple((f"hover 1 m, loss rotor {r}", f"hover_1m_rotor{r}_loss.json") for r in (1, 2, 3, 4))


@pytest.fixture(scope="module")
def hover():
    return run_cases("inprocess", workers=2, cases=HOVER_1M)


def _check(s, rotor):
    assert s["status"] == "completed", s.get("reason")
    assert s["detection"]["rotor"] == rotor and s["detection"]["delay"] <= 0.050
    alt = s["altitude"]
    assert alt["loss_after_fault"] <= 0.3
    assert alt["lowest_after_fault"] >= 0.7
    assert s["tracking"]["max_after_fault"] <= 0.5
    assert s["tracking"]["final"] <= 0.1


@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
def test_hover_1m_total_loss(hover, rotor):
    _check(hover[f"hover 1 m, loss rotor {rotor}"], rotor)


def test_hover_1m_total_loss_through_the_fmus():
    s = run_cases("cosim", workers=1, cases=HOVER_1M[2:3])["hover 1 m, loss rotor 3"]
    _check(s, 3)


def test_the_scenarios_are_shipped():
    assert all((SCENARIOS / f).is_file() for _, f in HOVER_1M)


def _course_loss(tmp_path, loe):
    """Rotor 1 losing ``loe`` of its effectiveness 0.1 s after the 5 s waypoint switch, with the
    noise of the recovery campaign's 85 % case there (``ssp/sweeps/recovery.json``)."""
    import json

    from quadfdi.orchestrator.run import run_scenario

    path = tmp_path / f"loe{loe}.json"
    path.write_text(json.dumps({
        "end": 7.5, "stepSize": 0.001, "seed": 167889735,
        "defaults": {"model": "plant", "action": "override"},
        "events": [{"time": 5.1, "model": "plant", "variable": "alpha[1]", "value": loe}]}))
    return run_scenario(path, out=tmp_path / f"out{loe}", quiet=True, plots=False)


def test_a_partial_loss_whose_estimate_overshoots_is_flown_on_what_is_left(tmp_path):
    """An 85 % loss: its raw estimate overshoots past give_up when it is isolated; the rotor is
    then not flown but probed (``probe_thrust``), so the estimate comes back to what is left
    instead of freezing there, and the rotor is flown on it. Commanded to zero instead, this
    flight gave the rotor up for good and ended worse than the total loss (0.705 m against
    0.675 m in the recovery campaign)."""
    import csv

    part, total = _course_loss(tmp_path, 0.85), _course_loss(tmp_path, 1.0)
    assert part["status"] == total["status"] == "completed"
    assert part["detection"]["rotor"] == total["detection"]["rotor"] == 1
    with open(tmp_path / "out0.85" / "results.csv") as f:
        modes = [int(float(r["controller.mode"])) for r in csv.DictReader(f)]
    assert modes[-1] == 5  # flown on its estimated effectiveness to the end
    assert part["tracking"]["max_after_fault"] < 0.5 * total["tracking"]["max_after_fault"]


TURNS = [  # (rotor, onset s, seed): the recovery campaign's worst onsets after a switch
    (1, 5.275, 167889735),  # the worst with the frozen-rate gains (0.83 m)
    (4, 5.3, 476169762),  # its worst with deviations 2-8 (0.597 m) and now (0.485 m)
    (3, 1.025, 853051477),  # 25 ms after the first switch: 0.572 m before deviation 9, 0.473 m
]


@pytest.mark.parametrize("rotor,onset,seed", TURNS)
def test_a_total_loss_in_the_turn_after_a_switch(tmp_path, rotor, onset, seed):
    """A loss in the turn after a waypoint switch, at onsets where the recovery campaign had
    its largest errors. The body spins up through zero gyroscopic coupling in its first 0.2 s;
    the spin-up gains (``design.spin_up_gains``) plan the pair's torque through it, the
    lowering allocation (controller deviation 8) shortens what the opposite rotor adds during
    the detection, and deviation 9 (the fault mode's tilt limit 0.7 rad and switching gain 8,
    the reference acceleration's filter over 1.0 s) brings these within 0.5 m: rotor 1 at
    5.275 s 0.57 -> 0.44 m, rotor 4 at 5.3 s 0.60 -> 0.485 m, rotor 3 at 1.025 s 0.57 -> 0.47 m
    (the campaign's seeds; flown 2.5 s past the loss, where the largest error is made within
    1 s)."""
    import json

    from quadfdi.orchestrator.run import run_scenario

    path = tmp_path / "turn.json"
    path.write_text(json.dumps({
        "end": onset + 2.5, "stepSize": 0.001, "seed": seed,
        "defaults": {"model": "plant", "action": "override"},
        "events": [{"time": onset, "model": "plant", "variable": f"alpha[{rotor}]",
                    "value": 1.0}]}))
    s = run_scenario(path, quiet=True, plots=False)
    assert s["status"] == "completed"
    assert s["detection"]["rotor"] == rotor
    assert s["altitude"]["loss_after_fault"] <= 0.3
    assert s["tracking"]["max_after_fault"] <= 0.5
