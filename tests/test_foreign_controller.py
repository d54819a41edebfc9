"""A controller the project did not write, swapped into the project's system: a plain PD
position and attitude controller (the class below, which imports nothing of quadfdi), built
by pythonfmu into a temporary folder, in a copy of ``ssp/SystemStructure.ssd`` in place of
ours under another file name, with a parameter set of its own.

It flies the square course; libcosim on the same SSD gives the same time series bit for bit;
``--engine inprocess`` (our components in this process beside the foreign FMU) gives the same
series too; ``quadfdi check`` and ``quadfdi run`` agree that the system is valid, also when the
foreign FMU is saved under our controller's name; our own controller FMU under another name is
still recognized as ours.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from quadfdi.orchestrator.cli import main
from quadfdi.orchestrator.libcosim_reference import run_libcosim
from quadfdi.orchestrator.run import run_scenario
from quadfdi.orchestrator.scenario import DEFAULT_SYSTEM, load_scenario

pytestmark = [pytest.mark.integration]

END = 20.0  # s: the whole square course (the last waypoint is the target from 13 s)
LIBCOSIM_END = 8.0  # s

CONTROLLER = '''"""A plain PD position and attitude controller for a quadrotor (NED, 3-2-1 Euler angles,
X layout: rotor 1 front-right, 2 front-left, 3 rear-left, 4 rear-right; 2 and 4 yaw positive).
No fault tolerance: the inputs fault and rotor are read and ignored."""
import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real

STATE = [f"{b}[{i}]" for b in ("eta", "pos", "eta_dot", "vel") for i in (1, 2, 3)]
REFS = [f"{b}[{i}]" for b in ("pos_ref", "vel_ref", "acc_ref") for i in (1, 2, 3)] + ["yaw_ref"]
PARAMS = {"mass": 0.716, "g": 9.81, "J_x": 0.00752, "J_y": 0.00752, "J_z": 0.0136,
          "arm": 0.1202, "mu": 0.016, "f_max": 6.0, "tilt_max": 0.5, "kp_pos": 4.0,
          "kd_pos": 3.6, "kp_att": 225.0, "kd_att": 24.0, "kp_yaw": 25.0, "kd_yaw": 8.0}


class PdAttitudeController(Fmi2Slave):
    author = "quadfdi tests"
    description = "PD position loop, PD attitude loop, four-rotor allocation"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = {n: 0.0 for n in STATE + REFS}
        self.fault = 0
        self.rotor = 0
        self.p = dict(PARAMS)
        self.thrust = [PARAMS["mass"] * PARAMS["g"] / 4.0] * 4  # hover until the first step
        self.eta_des = [0.0, 0.0, 0.0]
        self.mode = 0
        discrete = Fmi2Variability.discrete
        for n in STATE + REFS:
            self.register_variable(Real(n, causality=Fmi2Causality.input,
                                        getter=lambda n=n: self.u[n],
                                        setter=lambda v, n=n: self.u.__setitem__(n, v)))
        self.register_variable(Integer("fault", causality=Fmi2Causality.input,
                                       variability=discrete))
        self.register_variable(Integer("rotor", causality=Fmi2Causality.input,
                                       variability=discrete))
        for i in range(4):
            self.register_variable(Real(f"thrust_cmd[{i + 1}]", causality=Fmi2Causality.output,
                                        getter=lambda i=i: self.thrust[i]))
        self.register_variable(Integer("mode", causality=Fmi2Causality.output,
                                       variability=discrete))
        for i in range(3):
            self.register_variable(Real(f"eta_des[{i + 1}]", causality=Fmi2Causality.output,
                                        getter=lambda i=i: self.eta_des[i]))
        for n in PARAMS:
            self.register_variable(Real(n, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed,
                                        getter=lambda n=n: self.p[n],
                                        setter=lambda v, n=n: self.p.__setitem__(n, v)))

    def do_step(self, current_time, step_size):
        p, u = self.p, self.u
        phi, theta, psi = (u[f"eta[{i}]"] for i in (1, 2, 3))
        a = [u[f"acc_ref[{i}]"] + p["kp_pos"] * (u[f"pos_ref[{i}]"] - u[f"pos[{i}]"])
             + p["kd_pos"] * (u[f"vel_ref[{i}]"] - u[f"vel[{i}]"]) for i in (1, 2, 3)]
        up = max(p["g"] - a[2], 0.1 * p["g"])  # z points down; never ask for a free fall
        ax = math.cos(psi) * a[0] + math.sin(psi) * a[1]  # in the frame turned by the yaw
        ay = -math.sin(psi) * a[0] + math.cos(psi) * a[1]
        lim = p["tilt_max"]
        theta_d = max(-lim, min(lim, math.atan2(-ax, up)))
        phi_d = max(-lim, min(lim, math.atan2(ay * math.cos(theta_d), up)))
        psi_d = u["yaw_ref"]
        total = p["mass"] * up / max(0.3, math.cos(phi) * math.cos(theta))
        e_psi = math.atan2(math.sin(psi_d - psi), math.cos(psi_d - psi))
        tx = p["J_x"] * (p["kp_att"] * (phi_d - phi) - p["kd_att"] * u["eta_dot[1]"])
        ty = p["J_y"] * (p["kp_att"] * (theta_d - theta) - p["kd_att"] * u["eta_dot[2]"])
        tz = p["J_z"] * (p["kp_yaw"] * e_psi - p["kd_yaw"] * u["eta_dot[3]"])
        arm, mu = p["arm"], p["mu"]
        signs = ((-1, 1, -1), (1, 1, 1), (1, -1, -1), (-1, -1, 1))  # roll, pitch, yaw per rotor
        self.thrust = [min(max(total / 4 + sr * tx / (4 * arm) + sp * ty / (4 * arm)
                               + sy * tz / (4 * mu), 0.0), p["f_max"])
                       for sr, sp, sy in signs]
        self.eta_des = [phi_d, theta_d, psi_d]
        return True
'''

PD_SSV = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet version="1.0" name="pd" xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">
  <ssv:Parameters>
    <ssv:Parameter name="kp_pos"><ssv:Real value="4"/></ssv:Parameter>
    <ssv:Parameter name="tilt_max"><ssv:Real value="0.45"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
"""


@pytest.fixture(scope="module")
def pd_fmu(tmp_path_factory) -> Path:
    """The PD controller built by pythonfmu (in a child process: its builder changes sys.path)."""
    folder = tmp_path_factory.mktemp("pd")
    script = folder / "pd_attitude_controller.py"
    script.write_text(CONTROLLER)
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d",
                    str(folder), "--no-variable-step"], check=True, capture_output=True,
                   cwd=folder, timeout=120)
    return folder / "PdAttitudeController.fmu"


def swapped_system(folder: Path, fmu: Path, source: str = "resources/pd_controller.fmu") -> Path:
    """A copy of the project's system with ``fmu`` at ``source`` as the controller (without the
    alpha_hat inputs), bound to its own parameter set instead of controller_mocap.ssv."""
    folder.mkdir(parents=True)
    for ssv in DEFAULT_SYSTEM.glob("*.ssv"):
        shutil.copyfile(ssv, folder / ssv.name)
    (folder / "pd.ssv").write_text(PD_SSV)
    text = (DEFAULT_SYSTEM / "SystemStructure.ssd").read_text()
    for old, new in (('source="resources/controller.fmu"', f'source="{source}"'),
                     ('<ssd:ParameterBinding source="controller_mocap.ssv"/>',
                      '<ssd:ParameterBinding source="pd.ssv"/>')):
        assert text.count(old) == 1
        text = text.replace(old, new)
    # the PD controller has no use for the detector's estimates: no alpha_hat inputs, and the
    # SSD's controller connectors and connections for them go
    lines = [ln for ln in text.splitlines(keepends=True)
             if not ('name="alpha_hat[' in ln and 'kind="input"' in ln)
             and not 'endConnector="alpha_hat[' in ln]
    assert len(lines) == len(text.splitlines()) - 8
    text = "".join(lines)
    (folder / "SystemStructure.ssd").write_text(text)
    target = folder / source
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(fmu, target)
    return folder


def _scenario(folder: Path, system: Path, **fields) -> Path:
    data = json.loads((DEFAULT_SYSTEM / "scenarios" / "square_nominal.json").read_text())
    data.update({"system": str(system), "end": END, **fields})
    path = folder / "scenario.json"
    path.write_text(json.dumps(data))
    return path


def _csv(path: Path) -> dict[str, list[float]]:
    lines = path.read_text().splitlines()
    names = lines[0].split(",")
    cols = list(zip(*[[float(v) for v in line.split(",")] for line in lines[1:]]))
    return dict(zip(names, map(list, cols)))


@pytest.fixture(scope="module")
def flown(pd_fmu, fmu_dir, tmp_path_factory):
    """The swapped system flown once with each engine: (scenario, {engine: (summary, csv)})."""
    folder = tmp_path_factory.mktemp("flight")
    path = _scenario(folder, swapped_system(folder / "system", pd_fmu))
    runs = {}
    for engine in ("cosim", "inprocess"):
        out = folder / engine
        s = run_scenario(path, engine=engine, out=out, quiet=True, plots=engine == "cosim",
                         fmu_dir=fmu_dir)
        runs[engine] = (s, _csv(out / "results.csv"))
    return path, runs


def test_the_foreign_controller_flies_the_course(flown):
    path, runs = flown
    s, series = runs["cosim"]
    assert s["status"] == "completed" and s["steps"] == round(END / 0.001)
    tr = s["tracking"]
    # measured: RMS 0.022 m, max 0.048 m, 0.005 m from the last waypoint at 20 s
    assert tr["rms"] < 0.05 and tr["max"] < 0.1 and tr["final"] < 0.02
    assert s["alarms"] == [] and s["detection"] is None  # the detector raises no false alarm
    # it flew the square: it passed within 0.1 m of every corner, at 2 m altitude
    x, y, z = (series[f"plant.pos[{i}]"] for i in (1, 2, 3))
    for cx, cy in ((2.0, 0.0), (2.0, 2.0), (0.0, 2.0), (0.0, 0.0)):
        assert min((a - cx) ** 2 + (b - cy) ** 2 for a, b in zip(x, y)) < 0.1 ** 2, (cx, cy)
    assert max(abs(v + 2.0) for v in z) < 0.1
    assert max(abs(v) for v in series["controller.eta_des[1]"]) <= 0.45  # its own parameter set
    assert set(series["controller.mode"]) == {0.0}
    assert "flight_path.png" in s["files"]  # the quadrotor's summary and plots
    assert load_scenario(path).fmus["controller"].name == "pd_controller.fmu"


def test_libcosim_gives_the_same_time_series(flown, fmu_dir, tmp_path):
    """libcosim on the same SSD, over the first two legs (8 s, two turns: libcosim's recording
    costs seconds per simulated second), against the first 8 s of our run."""
    path, runs = flown
    ours = runs["cosim"][1]
    short = _scenario(tmp_path, load_scenario(path).system_path, end=LIBCOSIM_END)
    times, lc = run_libcosim(None, short, fmu_dir=fmu_dir)
    n = len(times)
    assert n == round(LIBCOSIM_END / 0.001) + 1 and times == ours["time"][:n]
    assert set(lc) == set(ours) - {"time"}
    worst = max(abs(a - b) for name, values in lc.items() for a, b in zip(values, ours[name]))
    assert worst == 0.0  # bit for bit, every output at every step


def test_our_components_in_process_beside_the_foreign_fmu(flown):
    _, runs = flown
    (s_in, a), (s_co, b) = runs["inprocess"], runs["cosim"]
    assert s_in["status"] == "completed" and s_in["engine"] == "inprocess"
    assert a.keys() == b.keys()
    worst = max(abs(x - y) for n in a for x, y in zip(a[n], b[n]))
    assert worst == 0.0


def test_check_and_run_agree_even_under_our_controllers_name(pd_fmu, tmp_path, capsys):
    """The foreign FMU saved as resources/controller.fmu is still checked against its own model
    description, not our controller class."""
    system = swapped_system(tmp_path / "system", pd_fmu, source="resources/controller.fmu")
    path = _scenario(tmp_path, system, end=0.05)
    assert main(["check", str(path)]) == 0
    out = capsys.readouterr()
    assert "controller: foreign FMU, checked against controller.fmu (modelDescription.xml)" \
        in out.out and out.err == ""
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet", "--no-plots"]) == 0
    # a parameter of our controller is refused by both: the FMU has none of that name
    bad = _scenario(tmp_path, system, end=0.05, parameters={"controller.rho_xy": 1.0})
    lines = []
    for argv in (["check", str(bad)], ["run", str(bad), "--quiet"]):
        assert main(argv) == 2
        lines.append(capsys.readouterr().err.strip().split(": error: ", 1)[1])
    assert lines[0] == lines[1]
    assert "parameters['controller.rho_xy']" in lines[0] and "kp_pos" in lines[0]


def test_our_own_fmu_under_another_name_is_still_ours(fmu_dir, tmp_path, capsys):
    system = swapped_system(tmp_path / "system", fmu_dir / "controller.fmu",
                            source="resources/mycontroller.fmu")
    text = (system / "SystemStructure.ssd").read_text()
    (system / "SystemStructure.ssd").write_text(text.replace('source="pd.ssv"',
                                                             'source="controller_mocap.ssv"'))
    path = _scenario(tmp_path, system, end=0.2)
    sc = load_scenario(path)
    assert sc.fmus == {} and sc.classes["controller"].__name__ == "Controller"
    assert main(["check", str(path)]) == 0
    assert "controller: project component, checked against its class Controller" in \
        capsys.readouterr().out
    ours = run_scenario(path, engine="cosim", out=tmp_path / "renamed", quiet=True,
                        plots=False, fmu_dir=fmu_dir)
    (tmp_path / "d").mkdir()
    default = _scenario(tmp_path / "d", DEFAULT_SYSTEM, end=0.2)
    ref = run_scenario(default, engine="cosim", out=tmp_path / "default", quiet=True,
                       plots=False, fmu_dir=fmu_dir)
    assert ours["status"] == ref["status"] == "completed"
    assert _csv(tmp_path / "renamed" / "results.csv") == _csv(tmp_path / "default" /
                                                              "results.csv")
