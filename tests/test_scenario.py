"""Scenario files: the project's scenarios load; every bad file is refused with an error naming
the file, the field, the value and what is allowed; ``quadfdi run`` turns that into exit code 2
and one line on stderr."""
from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

from mocks import DATA, OPEN_LOOP, write_scenario
from quadfdi.components import REGISTRY
from quadfdi.orchestrator.cli import main
from quadfdi.orchestrator.errors import InputFileError
from quadfdi.orchestrator.scenario import DEFAULT_SYSTEM, load_scenario
from quadfdi.orchestrator.system.ssd import load_ssd

BAD = DATA / "bad_scenarios"
SCENARIOS = sorted((DEFAULT_SYSTEM / "scenarios").glob("*.json"))

# file -> (field, value) the error must name
EXPECTED = {
    "unknown_key.json": ("duration", 5.0),
    "unknown_event_key.json": ("events[0].when", 0.5),
    "unknown_model.json": ("events[0].model", "plnt"),
    "unknown_variable.json": ("events[0].variable", "alpha[5]"),
    "output_variable.json": ("events[0].variable", "pos[3]"),
    "bad_action.json": ("events[1].action", "set"),
    "time_after_end.json": ("events[0].time", 5.0),
    "negative_time.json": ("events[0].time", -0.1),
    "time_off_grid.json": ("events[0].time", 0.0005),
    "negative_step.json": ("stepSize", -0.001),
    "step_not_dividing.json": ("stepSize", 0.003),
    "zero_end.json": ("end", 0),
    "non_numeric_value.json": ("events[0].value", "one"),
    "value_out_of_range.json": ("events[0].value", 1.5),
    "missing_value.json": ("events[0].value", None),
    "unknown_parameter.json": ("parameters['plant.mass_body']", "plant.mass_body"),
    "unknown_parameter_model.json": ("parameters['rotor.m_body']", "rotor.m_body"),
    "bad_parameter_value.json": ("parameters['plant.m_body']", -1.0),
    "non_integer_parameter.json": ("parameters['trajectory.n_waypoints']", 1.5),
    "inconsistent_parameter.json": ("parameters['plant.f_max']", 1.0),
    "bad_seed.json": ("seed", -3),
    "bad_system.json": ("system", "../nowhere"),
    "malformed.json": ("(syntax)", "line 2, column 27"),
    "duplicate_key.json": ("end", 2.0),
    "unknown_model.yaml": ("events[0].model", "rotor"),
    "malformed.yaml": ("(syntax)", "line 3, column 1"),
}


def test_corpus_is_complete():
    assert sorted(p.name for p in BAD.iterdir()) == sorted(EXPECTED)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_bad_scenario_names_file_field_value(name):
    path = BAD / name
    field, value = EXPECTED[name]
    with pytest.raises(InputFileError) as e:
        load_scenario(path)
    err = e.value
    assert (err.file, err.field, err.value) == (str(path), field, value)
    assert err.allowed
    text = str(err)
    assert text.startswith(f"{path}: {field} = {value!r} is not allowed: ")
    assert "\n" not in text


def test_missing_scenario_file(tmp_path):
    path = tmp_path / "nowhere.json"
    with pytest.raises(InputFileError) as e:
        load_scenario(path)
    assert (e.value.file, e.value.field, e.value.value) == (str(path), "(file)", str(path))


@pytest.mark.parametrize("name", sorted(EXPECTED) + ["nowhere.json"])
def test_cli_exits_2_with_one_line(name, capsys):
    code = main(["run", str(BAD / name), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1
    assert str(BAD / name) in err
    assert "Traceback" not in err


def test_cli_bad_scenario_in_a_fresh_process(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "quadfdi.orchestrator.cli", "run",
                           str(BAD / "bad_parameter_value.json"), "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert "bad_parameter_value.json" in lines[0] and "plant.m_body" in lines[0]
    assert "-1.0" in lines[0] and "within (0, inf]" in lines[0]


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_project_scenarios_load(path):
    registry = REGISTRY
    sc = load_scenario(path, registry)
    assert sc.step_size == 0.001
    assert sc.n_steps == round(sc.end / 0.001)
    assert sc.system.file == DEFAULT_SYSTEM / "SystemStructure.ssd"
    assert all(ev.time <= sc.end for ev in sc.events)  # libcosim resets modifiers at end
    faults = [ev for ev in sc.events if ev.variable.startswith("alpha[")]
    assert all(ev.model == "plant" and ev.action == "override" for ev in faults)


def test_project_scenarios_cover_the_paper_cases():
    from quadfdi.orchestrator.paper_cases import CASES

    names = {p.stem for p in SCENARIOS}
    assert names >= {"square_nominal", "square_rotor2_loe20", "square_rotor2_loe60",
                     "square_rotor2_loss", "square_rotor1_loss", "square_rotor3_loss",
                     "square_rotor4_loss", "square_gust_rotor2_loss", "square_gust",
                     "hover_rotor2_loss"}
    assert names == {f.split(".")[0] for _, f in CASES}  # every shipped scenario is a case
    registry = REGISTRY
    hover = load_scenario(DEFAULT_SYSTEM / "scenarios" / "hover_rotor2_loss.json", registry)
    assert hover.params["trajectory"].n_waypoints == 1 and hover.end == 30.0
    gust = load_scenario(DEFAULT_SYSTEM / "scenarios" / "square_gust_rotor2_loss.json", registry)
    # a sharp-edged gust: the plant's wind inputs overridden from 1 s to 2 s
    assert [(e.time, e.variable, e.action) for e in gust.events] == [
        (1.0, "wind_force[1]", "override"), (1.0, "wind_moment[1]", "override"),
        (2.0, "wind_force[1]", "reset"), (2.0, "wind_moment[1]", "reset"),
        (10.0, "alpha[2]", "override")]
    loe = load_scenario(DEFAULT_SYSTEM / "scenarios" / "square_rotor2_loe60.json", registry)
    assert [(e.step, e.value) for e in loe.events] == [(3000, 0.6)]


def test_seed_reaches_components_with_a_seed_unless_set(tmp_path):
    path = write_scenario(tmp_path, system=str(OPEN_LOOP), end=0.01, stepSize=0.001, seed=11)
    assert load_scenario(path).params["wind"].seed == 11
    path = write_scenario(tmp_path, system=str(OPEN_LOOP), end=0.01, stepSize=0.001, seed=11,
                          parameters={"wind.seed": 4})
    assert load_scenario(path).params["wind"].seed == 4


def test_vector_parameter_as_list_defaults_variable_and_yaml(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(f"system: {OPEN_LOOP}\nend: 0.01\nstepSize: 0.001\n"
                    "parameters: {{wind.gust_force: [1, 2, 3]}}\n"
                    "defaults: {{model: plant, variable: 'alpha[3]', action: bias}}\n"
                    "events: [{{time: 0.005, value: 0.5}}]\n".replace("{{", "{").replace("}}", "}"))
    sc = load_scenario(path)
    assert sc.params["wind"].gust_force == (1.0, 2.0, 3.0)
    assert sc.parameters["wind"] == {"gust_force[1]": 1.0, "gust_force[2]": 2.0,
                                     "gust_force[3]": 3.0}
    (ev,) = sc.events
    assert (ev.step, ev.model, ev.variable, ev.action, ev.value) == (5, "plant", "alpha[3]",
                                                                      "bias", 0.5)


def test_scenario_without_system_uses_the_project_ssp(tmp_path):
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"end": 1.0}))
    sc = load_scenario(path, REGISTRY)
    assert sc.system_path == DEFAULT_SYSTEM
    assert sc.step_size == 0.001  # from the SSD's osp:FixedStepAlgorithm
    assert Path(DEFAULT_SYSTEM, "SystemStructure.ssd").is_file()


def test_a_profile_name_applies_to_every_component_that_has_it(tmp_path):
    from quadfdi.components.controller import PROFILES as CONTROLLER
    from quadfdi.components.detector import PROFILES as DETECTOR
    from quadfdi.components.sensors import OUTDOOR

    sc = load_scenario(write_scenario(tmp_path, "o.json", system=str(DEFAULT_SYSTEM), end=1.0,
                                      profiles="outdoor"))
    assert sc.params["sensors"] == dataclasses.replace(OUTDOOR, seed=0)
    assert sc.params["detector"] == DETECTOR["outdoor"]
    assert sc.params["controller"] == CONTROLLER["outdoor"]
    assert sc.params["plant"] == REGISTRY["plant"].default_params()
    # a dict picks per component; the scenario's own parameters and seed still win
    sc = load_scenario(write_scenario(tmp_path, "d.json", system=str(DEFAULT_SYSTEM), end=1.0,
                                      seed=5, profiles={"sensors": "ideal"},
                                      parameters={"sensors.scale": 3.0}))
    assert sc.params["sensors"].scale == 3.0 and sc.params["sensors"].seed == 5
    assert sc.params["sensors"].sigma_pos == (0.0, 0.0, 0.0)
    assert sc.params["detector"] == DETECTOR["mocap"]


@pytest.mark.parametrize("profiles, field, allowed", [
    ("indoor", "profiles", "a profile some component has: ideal, mocap, outdoor"),
    ({"sensors": "indoor"}, "profiles['sensors']", "a profile of sensors next to the SSD: "
                                                    "ideal, mocap, outdoor"),
    ({"rotor": "ideal"}, "profiles['rotor']", "one of the components"),
    (["ideal"], "profiles", "one profile name for all"),
])
def test_a_bad_profile_is_refused(tmp_path, profiles, field, allowed):
    path = write_scenario(tmp_path, "p.json", system=str(DEFAULT_SYSTEM), end=1.0,
                          profiles=profiles)
    with pytest.raises(InputFileError) as e:
        load_scenario(path)
    assert e.value.field == field and allowed in e.value.allowed
