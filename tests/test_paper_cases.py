"""The paper's cases (§5) in the closed loop, in-process, with the targets of the issue."""
import pytest

from quadfdi.orchestrator.paper_cases import predicted_spin_rate, run_cases

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def cases():
    return run_cases("inprocess", workers=2)


def test_all_complete(cases):
    assert {n: s["status"] for n, s in cases.items()} == {n: "completed" for n in cases}


def test_nominal_flight(cases):
    s = cases["nominal"]
    assert s["alarms"] == []
    assert s["tracking"]["rms"] <= 0.05
    assert s["tracking"]["final"] <= 0.1


def test_loe_20_raises_no_alarm(cases):
    s = cases["LOE 20 % rotor 2"]
    assert s["alarms"] == [] and s["detection"] is None
    assert s["tracking"]["final"] <= 0.1


def test_loe_60_alarms_are_pulled_back(cases):
    s = cases["LOE 60 % rotor 2"]
    assert all(off is not None for _, off in s["alarms"])
    # isolated on its rotor and flown on what is left of it (the decision still clears): no
    # worse than before the isolation margin, when it was never isolated (0.34 m)
    assert s["detection"]["rotor"] == 2
    assert s["tracking"]["max_after_fault"] <= 0.34
    assert s["tracking"]["final"] <= 0.1


@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
def test_total_loss(cases, rotor):
    s = cases[f"loss rotor {rotor}"]
    assert s["detection"]["rotor"] == rotor
    assert s["detection"]["delay"] <= 0.050
    assert s["tracking"]["max_after_fault"] <= 1.5
    assert s["tracking"]["final"] <= 0.1
    assert s["alarms"][-1][1] is None  # the fault mode holds to the end


def test_gust_alarms_end_with_the_gust(cases):
    for name in ("gust", "gust + loss rotor 2"):
        s = cases[name]
        gust_alarms = [a for a in s["alarms"] if a[0] < 5.0]
        assert gust_alarms, name  # the gust is strong enough to raise the residual flag
        assert all(off is not None and off <= 2.0 + 0.6 for _, off in gust_alarms), name
    s = cases["gust + loss rotor 2"]
    assert s["detection"]["rotor"] == 2 and s["detection"]["delay"] <= 0.050
    assert s["tracking"]["final"] <= 0.1
    assert cases["gust"]["detection"] is None


def test_steady_spin_rate(cases):
    """The spin is the physics' mu m g / yaw damping: in two-rotor flight the rotor opposite the
    lost one is off, so its reaction torque does not slow the spin, with or without noise."""
    for name in ("ideal: hover, loss 2", "hover, loss rotor 2"):
        spin = abs(cases[name]["spin_rate"]["mean_last_2s"])
        assert spin == pytest.approx(predicted_spin_rate(), rel=0.01), name


@pytest.mark.parametrize("name, delay", [("ideal: loss rotor 2", 0.025),
                                         ("2x noise: loss rotor 2", 0.08),
                                         ("10 ms: loss rotor 2", 0.08),
                                         ("outdoor: loss rotor 2", 0.1)])
def test_other_sensors(cases, name, delay):
    s = cases[name]
    assert s["detection"]["rotor"] == 2 and s["detection"]["delay"] <= delay
    assert s["tracking"]["final"] <= (0.5 if "outdoor" in name else 0.1)
    assert cases["outdoor: nominal"]["alarms"] == []
