"""Multi-rate stepping: a component declared in the SSD (``osp:StepSizeHint``, as libcosim reads
it) steps every n base steps. The master's semantics on mock components (libcosim's
``fixed_step_algorithm``: who steps when, with which step, when values cross), the SSD and CLI
side (writing, reading and refusing step sizes), and on the quadrotor the two engines and
libcosim agree bit for bit on a multi-rate system."""
from __future__ import annotations

import csv
import json
import zipfile
from pathlib import Path

import pytest

from mocks import MOCK_SYSTEM, REGISTRY, write_scenario
from quadfdi.orchestrator.errors import InputFileError, QuadfdiError
from quadfdi.orchestrator.master import GAUSS_SEIDEL, Observer
from quadfdi.orchestrator.run import build_master, run_scenario
from quadfdi.orchestrator.scenario import DEFAULT_SYSTEM, load_scenario
from quadfdi.orchestrator.system import load_ssd
from quadfdi.orchestrator.system.pack import pack_ssp
from quadfdi.orchestrator.system.stepsizes import with_step_sizes, write_system

NS = 100_000_000  # the mock system's base step, 0.1 s, in ns


class Seen(Observer):
    """Every output the master shows observers, per step."""

    def __init__(self):
        self.rows = []

    def observe(self, k, t, outputs):
        self.rows.append((k, t, [list(o) for o in outputs]))


def _mock(tmp_path, sizes, method="jacobi", observers=(), **fields):
    folder = tmp_path / "system"
    write_system(MOCK_SYSTEM, folder, sizes)
    sc = load_scenario(write_scenario(tmp_path, system=str(folder), **fields), REGISTRY)
    master = build_master(sc, method)
    result = master.run(sc.n_steps, sc.events, observers)
    return sc, result, {s.name: s.component for s in master.slaves}


# --- the master's semantics ----------------------------------------------------------------
def test_a_slow_slave_steps_on_its_own_grid_with_its_own_step(tmp_path):
    sc, result, comps = _mock(tmp_path, {"counter": 0.2})
    assert sc.step_factors == {"counter": 2}
    assert result.status == "completed" and result.steps == 10
    # do_step(t_k, t_{k+2} - t_k) at k = 0, 2, 4, ...: five steps of 0.2 s on the ns clock
    assert comps["counter"].times == [k * NS / 1e9 for k in range(0, 10, 2)]
    assert comps["counter"].time == 10 * NS / 1e9
    assert comps["counter"].n == 5


def test_outputs_of_a_slow_slave_are_held_until_its_step_ends(tmp_path):
    seen = Seen()
    _, _, comps = _mock(tmp_path, {"counter": 0.2}, observers=[seen])
    # observers see the counter's outputs of its last completed step (c, time), never the
    # values of a step still under way
    assert [row[2][0] for row in seen.rows] == [
        [float(k // 2), k // 2 * 2 * NS / 1e9] for k in range(11)]
    assert [row[1] for row in seen.rows] == [k * NS / 1e9 for k in range(11)]
    # counter.c reaches relay.x when the counter's step ends (every 2nd base step); the relay
    # holds it one step, the log sees it one step later: Jacobi's hop per connection
    seen = [row[1] for row in comps["log"].seen]
    assert seen == [0.0, 0.0, 0.0, 1.0, 1.0, 2.0, 2.0, 3.0, 3.0, 4.0]


def test_inputs_of_a_slow_slave_are_sampled_on_its_grid(tmp_path):
    _, _, comps = _mock(tmp_path, {"log": 0.3})
    # single-rate the log sees k - 1 at step k; at a 0.3 s step it steps at k = 0, 3, 6, 9
    # (the last step runs to 1.2 s, past the stop time, as in libcosim) with what the relay
    # held at t_k
    assert [row[0] for row in comps["log"].seen] == [k * NS / 1e9 for k in (0, 3, 6, 9)]
    assert [row[1] for row in comps["log"].seen] == [0.0, 2.0, 5.0, 8.0]


def test_an_override_reaches_a_slow_slave_at_its_next_step(tmp_path):
    ev = {"time": 0.4, "model": "log", "variable": "x", "action": "override", "value": 42.0}
    _, _, comps = _mock(tmp_path, {"log": 0.3}, events=[ev])
    assert [row[1] for row in comps["log"].seen] == [0.0, 2.0, 42.0, 42.0]


def test_factor_one_is_the_single_rate_master(tmp_path):
    sc, _, comps = _mock(tmp_path, {"counter": 0.1, "log": 0.1})
    assert sc.step_factors == {}
    assert [row[1] for row in comps["log"].seen] == [0.0] + [float(k - 1) for k in range(1, 10)]


def test_gauss_seidel_with_step_factors_is_refused(tmp_path):
    with pytest.raises(QuadfdiError, match="multi-rate system runs with 'jacobi'"):
        _mock(tmp_path, {"counter": 0.2}, method=GAUSS_SEIDEL)


# --- the SSD side ----------------------------------------------------------------------------
def test_step_sizes_are_written_read_replaced_and_removed(tmp_path):
    ssd = tmp_path / "a" / "SystemStructure.ssd"
    write_system(MOCK_SYSTEM, ssd.parent, {"relay": 0.5})
    assert load_ssd(ssd).element("relay").step_size == 0.5
    assert load_ssd(ssd).element("log").step_size is None
    again = tmp_path / "b"
    again.mkdir()
    (again / "SystemStructure.ssd").write_bytes(with_step_sizes(ssd, {"relay": 0.2, "log": 0.3}))
    text = (again / "SystemStructure.ssd").read_text()
    assert text.count("osp:StepSizeHint") == 2  # replaced, not added
    system = load_ssd(again)
    assert (system.element("relay").step_size, system.element("log").step_size) == (0.2, 0.3)
    (again / "SystemStructure.ssd").write_bytes(with_step_sizes(again, {"relay": None}))
    assert load_ssd(again).element("relay").step_size is None
    with pytest.raises(InputFileError, match="'nope' is not allowed: a component of the system"):
        with_step_sizes(again, {"nope": 0.1})


@pytest.mark.parametrize("value, allowed", [
    ("0.15", "a whole multiple of the base step 0.1 s"),
    ("0.05", "a whole multiple of the base step 0.1 s"),
    ("-0.1", "a step size > 0"),
    ("fast", "a number"),
])
def test_a_bad_step_size_names_the_file_the_component_and_what_is_allowed(tmp_path, value,
                                                                         allowed):
    folder = tmp_path / "system"
    ssd = write_system(MOCK_SYSTEM, folder, {"relay": 0.2})
    ssd.write_text(ssd.read_text().replace('value="0.2"', f'value="{value}"'))
    with pytest.raises(InputFileError) as err:
        load_scenario(write_scenario(tmp_path, system=str(folder)), REGISTRY)
    text = str(err.value)
    assert str(ssd) in text and value in text and allowed in text
    assert "relay" in text or "StepSizeHint" in text


def _cli(args, capsys) -> tuple[int, str]:
    from quadfdi.orchestrator.cli import main

    try:
        code = main(args)
    except SystemExit as e:  # argparse's own refusals
        code = e.code
    return code, capsys.readouterr().err


def test_quadfdi_ssp_packs_step_sizes_and_refuses_bad_ones(tmp_path, capsys):
    out = pack_ssp(DEFAULT_SYSTEM, out=tmp_path / "mr.ssp", allow_missing_fmus=True,
                   step_sizes={"trajectory": 0.01, "wind": 0.005})
    with zipfile.ZipFile(out) as z:
        assert z.read("SystemStructure.ssd").count(b"osp:StepSizeHint") == 2
    sizes = {e.name: e.step_size for e in load_ssd(out).elements}
    assert sizes == {"plant": None, "sensors": None, "controller": None, "detector": None,
                     "trajectory": 0.01, "wind": 0.005}
    cli = ["ssp", "--allow-missing-fmus", "--out", str(tmp_path / "x.ssp")]
    code, err = _cli(cli + ["--step-size", "trajectory"], capsys)
    assert code == 2 and "COMPONENT=SECONDS" in err
    code, err = _cli(cli + ["--step-size", "rotor=0.01"], capsys)
    assert code == 2 and "'rotor' is not allowed: a component of the system" in err
    assert "Traceback" not in err and not (tmp_path / "x.ssp").exists()


# --- the quadrotor, both engines and libcosim --------------------------------------------------
def _results(path: Path) -> tuple[list, dict]:
    with path.open() as f:
        rows = csv.reader(f)
        names = next(rows)
        cols = list(zip(*[[float(v) for v in row] for row in rows]))
    return list(cols[0]), {n: list(c) for n, c in zip(names[1:], cols[1:])}


@pytest.mark.integration
def test_engines_and_libcosim_agree_bit_for_bit_on_a_multirate_system(fmu_dir, tmp_path):
    from quadfdi.orchestrator.libcosim_reference import assemble_system, run_libcosim

    ssd = write_system(DEFAULT_SYSTEM, tmp_path / "system", {"trajectory": 0.01, "wind": 0.005})
    data = json.loads((DEFAULT_SYSTEM / "scenarios" / "square_gust_rotor2_loss.json").read_text())
    data.update(system=str(ssd.parent), end=4.0)
    data["events"] = [e for e in data["events"] if e["time"] <= 4.0]
    scenario = tmp_path / "multirate.json"
    scenario.write_text(json.dumps(data))
    assert load_scenario(scenario).step_factors == {"trajectory": 10, "wind": 5}
    runs = {}
    for engine in ("inprocess", "cosim"):
        rep = run_scenario(scenario, engine=engine, out=tmp_path / engine, quiet=True,
                           plots=False, fmu_dir=fmu_dir)
        assert rep["status"] == "completed"
        runs[engine] = _results(tmp_path / engine / "results.csv")
    assert runs["inprocess"] == runs["cosim"]
    times, series = runs["cosim"]
    ref = series["trajectory.pos_ref[1]"]
    # the trajectory's outputs change only on its 10 ms grid (held in between)
    assert all(ref[k] == ref[k - 1] for k in range(1, len(ref)) if k % 10)
    assert any(ref[k] != ref[k - 1] for k in range(10, len(ref), 10))
    system = assemble_system(fmu_dir, dest=tmp_path / "lc", ssd=ssd)
    lc_times, lc = run_libcosim(system, scenario, variables=list(series))
    assert lc_times == times
    diff = [(name, k) for name in series for k, (a, b) in enumerate(zip(series[name], lc[name]))
            if a != b]
    assert not diff, f"{len(diff)} values differ, first {diff[0]}"
    # and the multi-rate system is another system: it differs from the single-rate one
    data["system"] = str(DEFAULT_SYSTEM)
    single = tmp_path / "single.json"
    single.write_text(json.dumps(data))
    run_scenario(single, engine="inprocess", out=tmp_path / "single", quiet=True, plots=False)
    assert _results(tmp_path / "single" / "results.csv")[1] != series
