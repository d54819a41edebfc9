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
