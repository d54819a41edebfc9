"""The fixed-step master with mock components: step count, exact times, event timing, modifier
meanings, Jacobi versus Gauss-Seidel, initialization, wiring from an SSD, failures."""
from __future__ import annotations

import pytest

from mocks import REGISTRY, Counter, CounterParams, write_scenario
from quadfdi.orchestrator.run import build_master, run_scenario
from quadfdi.orchestrator.master import GAUSS_SEIDEL, Master, Observer
from quadfdi.orchestrator.scenario import load_scenario
from quadfdi.orchestrator.slaves import InProcessSlave


def _run(tmp_path, method="jacobi", order=None, observers=(), **fields):
    sc = load_scenario(write_scenario(tmp_path, **fields), REGISTRY)
    master = build_master(sc, method, order)
    result = master.run(sc.n_steps, sc.events, observers)
    comps = {s.name: s.component for s in master.slaves}
    return result, comps


def _x(comps):
    """log.x seen at the start of each step."""
    return [row[1] for row in comps["log"].seen]


def test_step_count_is_end_over_step_and_times_are_k_dt(tmp_path):
    result, comps = _run(tmp_path, end=20.0, stepSize=0.001)
    assert result.status == "completed"
    assert result.steps == 20000
    # never a running sum: libcosim's clock, an integer count of nanoseconds
    assert comps["counter"].times == [k * 1_000_000 / 1e9 for k in range(20000)]
    assert result.stop_time == 20000 * 0.001
    assert comps["counter"].n == 20000


def test_ssd_default_experiment_gives_end_and_step(tmp_path):
    result, comps = _run(tmp_path)  # mock SSD: stopTime 1, baseStepSize 0.1
    assert result.steps == 10
    assert comps["counter"].times[-1] == 9 * 100_000_000 / 1e9


def test_initialization_propagates_through_a_chain(tmp_path):
    # counter.c = 5 reaches log.x through the relay only if initialization settles in 2 passes
    result, comps = _run(tmp_path, parameters={"counter.start": 5.0})
    assert _x(comps)[0] == 5.0


def test_jacobi_delays_each_hop_by_one_step(tmp_path):
    _, comps = _run(tmp_path)
    # relay steps from counter.c at t_k (= k); log sees the relay's output of t_k (= k - 1)
    assert _x(comps) == [0.0] + [float(k - 1) for k in range(1, 10)]


def test_gauss_seidel_passes_values_within_the_step(tmp_path):
    _, comps = _run(tmp_path, method=GAUSS_SEIDEL, order=["counter", "relay", "log"])
    # counter steps first (c = k + 1), the relay at once with it, then the log
    assert _x(comps) == [float(k + 1) for k in range(10)]
    _, comps = _run(tmp_path, method=GAUSS_SEIDEL, order=["log", "relay", "counter"])
    assert _x(comps) == _x(_run(tmp_path)[1])  # reversed order: the same as Jacobi here


def test_override_is_first_seen_by_the_step_starting_at_its_time(tmp_path):
    ev = {"time": 0.5, "model": "log", "variable": "x", "action": "override", "value": 42.0}
    _, comps = _run(tmp_path, events=[ev])
    x = _x(comps)
    assert x[4] == 3.0 and x[5:] == [42.0] * 5
    assert comps["log"].seen[5][0] == 5 * 100_000_000 / 1e9


def test_bias_adds_to_the_connected_value_until_reset(tmp_path):
    events = [{"time": 0.3, "model": "log", "variable": "x", "action": "bias", "value": 100.0},
              {"time": 0.6, "model": "log", "variable": "x", "action": "reset"}]
    _, comps = _run(tmp_path, events=events)
    plain = [0.0] + [float(k - 1) for k in range(1, 10)]
    assert _x(comps) == [v + 100.0 if 3 <= k < 6 else v for k, v in enumerate(plain)]


def test_bias_and_override_of_unconnected_inputs(tmp_path):
    events = [{"time": 0.2, "model": "log", "variable": "z", "action": "bias", "value": 2.0},
              {"time": 0.4, "model": "log", "variable": "z", "action": "reset"},
              {"time": 0.1, "model": "log", "variable": "flag", "action": "override", "value": 3},
              {"time": 0.7, "model": "log", "variable": "flag", "action": "reset"}]
    _, comps = _run(tmp_path, events=events)
    z = [row[2] for row in comps["log"].seen]
    flag = [row[3] for row in comps["log"].seen]
    assert z == [1.0, 1.0, 3.0, 3.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]  # own value 1 + bias 2
    assert flag == [0, 3, 3, 3, 3, 3, 3, 0, 0, 0]
    assert isinstance(flag[1], int)


def test_a_new_event_replaces_the_modifier_and_same_step_events_apply_in_file_order(tmp_path):
    events = [{"time": 0.2, "model": "log", "variable": "x", "action": "override", "value": 7.0},
              {"time": 0.2, "model": "log", "variable": "x", "action": "override", "value": 8.0},
              {"time": 0.5, "model": "log", "variable": "x", "action": "bias", "value": 1.0}]
    _, comps = _run(tmp_path, events=events)
    x = _x(comps)
    assert x[2:5] == [8.0, 8.0, 8.0]
    assert x[5:] == [float(k - 1) + 1.0 for k in range(5, 10)]  # bias on the connected value, not 8


def test_slave_exception_fails_the_run_and_observers_finish(tmp_path):
    class Bomb(Counter):
        @classmethod
        def default_params(cls):
            return CounterParams(fail_at=0.3)

    finished = []

    class Spy(Observer):
        def observe(self, k, t, outputs):
            finished.append(k)

        def finish(self, result):
            finished.append(result.status)

    result, comps = _run(tmp_path, observers=[Spy()])
    assert result.status == "completed"
    sc = load_scenario(write_scenario(tmp_path), dict(REGISTRY, counter=Bomb))
    result = build_master(sc).run(sc.n_steps, sc.events, [Spy()])
    assert result.status == "failed"
    assert result.error.slave == "counter"
    assert result.error.time == pytest.approx(0.3)
    assert "RuntimeError: boom" in str(result.error)
    assert result.steps == 3
    assert finished[-1] == "failed" and finished[-2] == 3


def test_observer_can_stop_the_run_as_crashed(tmp_path):
    class StopAt3(Observer):
        def observe(self, k, t, outputs):
            return "lost" if k == 3 else None

    result, comps = _run(tmp_path, observers=[StopAt3()])
    assert (result.status, result.steps, result.reason) == ("crashed", 3, "lost")
    assert result.stop_time == 3 * 100_000_000 / 1e9
    assert len(comps["counter"].times) == 3


def test_failed_run_writes_summary(tmp_path):
    class Bomb(Counter):
        @classmethod
        def default_params(cls):
            return CounterParams(fail_at=0.5)

    path = write_scenario(tmp_path)
    summary = run_scenario(path, out=tmp_path / "out", quiet=True,
                           registry=dict(REGISTRY, counter=Bomb))
    assert summary["status"] == "failed"
    assert "counter" in summary["error"] and "t = 0.5" in summary["error"]
    assert (tmp_path / "out" / "summary.json").is_file()
    lines = (tmp_path / "out" / "results.csv").read_text().splitlines()
    assert lines[0] == "time,counter.c,counter.time,relay.y,log.echo"
    assert len(lines) == 1 + 6  # t = 0 .. 0.5, what the run produced


def test_master_refuses_bad_wiring_and_options():
    slaves = [InProcessSlave("counter", Counter), InProcessSlave("relay", REGISTRY["relay"])]
    with pytest.raises(Exception, match="no output 'nope'"):
        Master(slaves, [("counter", "nope", "relay", "x")], 0.1)
    with pytest.raises(Exception, match="no slave named 'ghost'"):
        Master(slaves, [("ghost", "c", "relay", "x")], 0.1)
    with pytest.raises(ValueError, match="every slave once"):
        Master(slaves, [], 0.1, method=GAUSS_SEIDEL, order=["counter"])
    with pytest.raises(ValueError, match="step_size"):
        Master(slaves, [], 0.0)


def test_recorder_interval_keeps_the_last_step(tmp_path):
    from quadfdi.orchestrator.observers import Recorder

    rec = Recorder(["counter.c", "log.echo"], output_interval=4)
    _run(tmp_path, observers=[rec])
    assert rec.times == [0.0, 4 * 0.1, 8 * 0.1, 10 * 0.1]
    assert rec.column("counter.c") == [0.0, 4.0, 8.0, 10.0]
    assert rec.column("relay.y") is None


def test_ssd_connector_that_disagrees_with_its_class_is_refused(tmp_path):
    from quadfdi.components.interface import Var
    from quadfdi.orchestrator.errors import InputFileError

    class IntRelay(REGISTRY["relay"]):
        INPUTS = (Var("x", "", "", "Integer"),)

    sc = load_scenario(write_scenario(tmp_path), dict(REGISTRY, relay=IntRelay))
    with pytest.raises(InputFileError) as e:
        build_master(sc)
    assert e.value.field == "Component[relay].Connector[x]"
    assert e.value.value == "Real" and "Integer" in e.value.allowed
    assert e.value.file.endswith("SystemStructure.ssd")


def test_cli_gauss_seidel_order(tmp_path, capsys):
    from mocks import OPEN_LOOP
    from quadfdi.orchestrator.cli import main

    path = write_scenario(tmp_path, system=str(OPEN_LOOP), end=0.05, stepSize=0.001)
    assert main(["run", str(path), "--method", "gauss-seidel", "--order", "wind,trajectory,plant",
                 "--quiet", "--no-plots", "--out", str(tmp_path / "gs")]) == 0
    assert main(["run", str(path), "--method", "gauss-seidel", "--order", "plant,wind",
                 "--quiet", "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err
    assert "every slave once" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("end, step", [(20.0, 0.001), (0.999, 0.003), (0.7, 0.0001)])
def test_run_info_step_time_is_the_master_clock(tmp_path, end, step):
    """RunInfo.step_time(k), which observers plan with, is the master's clock: the times the
    components are stepped at, and a completed run's stop time."""
    class Info(Observer):
        def start(self, info):
            self.info = info

    seen = Info()
    result, comps = _run(tmp_path, observers=[seen], end=end, stepSize=step)
    info = seen.info
    assert result.status == "completed"
    assert result.stop_time == info.step_time(result.steps)
    assert comps["counter"].times == [info.step_time(k) for k in range(result.steps)]
