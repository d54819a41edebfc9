"""Plant (eqs. 1-7): free fall, hover, torque signs, conservation, saturation, lag, LOE."""
import dataclasses
import math

import pytest

from quadfdi.components.airframe import HUMMINGBIRD, ModelParams, PlantParams, model_of
from quadfdi.components.params import ParameterError, with_values
from quadfdi.components.plant import Plant, constants, derivative
from quadfdi.components.rigidbody import (body_rates, body_z_axis, gyro, h_times, hdot_omega,
                                          mixer)

DT = 1e-3
IDX = Plant.input_index()
OUT = Plant.output_index()


def run(plant, seconds, dt=DT):
    for k in range(int(round(seconds / dt))):
        plant.step(k * dt, dt)


def test_airframe_consequences():
    p = HUMMINGBIRD
    assert p.mass == pytest.approx(0.716)
    assert p.hover_thrust == pytest.approx(1.756, abs=1e-3)
    assert p.hover_thrust / p.f_max == pytest.approx(0.29, abs=0.01)
    assert p.omega_max == pytest.approx(838.0, rel=1e-3)


def test_free_fall_without_drag_is_exact():
    p = with_values(PlantParams(), {"drag_x": 0.0, "drag_y": 0.0, "drag_z": 0.0,
                                    "tau_up": 0.0, "tau_down": 0.0})
    plant = Plant(p)
    plant.reset()
    run(plant, 0.5)
    z0 = p.pos0[2]
    assert plant.get("pos[3]") == pytest.approx(z0 + 0.5 * p.g * 0.25, abs=1e-12)
    assert plant.get("vel[3]") == pytest.approx(p.g * 0.5, abs=1e-12)
    assert plant.get("pos[1]") == 0.0 and plant.get("eta[1]") == 0.0


def test_hover_is_an_equilibrium():
    plant = Plant()
    for i in range(4):
        plant.u[IDX[f"thrust_cmd[{i + 1}]"]] = HUMMINGBIRD.hover_thrust
    run(plant, 1.0)
    assert max(abs(v - s) for v, s in zip(plant.y[:12], [0, 0, 0, 0, 0, -2.0] + [0] * 6)) < 1e-12


@pytest.mark.parametrize("rotor,signs", [
    (1, (-1, 1, -1)),   # front-right: roll left, nose up, yaw negative
    (2, (1, 1, 1)),     # front-left
    (3, (1, -1, -1)),   # rear-left
    (4, (-1, -1, 1)),   # rear-right
])
def test_sign_of_each_rotor_torque(rotor, signs):
    """Extra thrust on one rotor turns the body as eq. (4) says."""
    p = with_values(PlantParams(), {"tau_up": 0.0, "tau_down": 0.0})
    plant = Plant(p)
    for i in range(4):
        plant.u[i] = p.hover_thrust + (0.2 if i == rotor - 1 else 0.0)
    run(plant, 0.05)
    rates = [plant.get(f"omega[{i}]") for i in (1, 2, 3)]
    for r, s in zip(rates, signs):
        assert r * s > 1e-4, (rotor, rates)
    assert plant.get("vel[3]") < 0.0  # more thrust: climbs (NED)


def test_mixer_matches_plant_torques():
    """The mixer used by the controller is the plant's eq. (4)."""
    p = HUMMINGBIRD
    m = mixer(p.l_w, p.l_l, p.mu)
    f = (1.0, 2.0, 0.5, 3.0)
    tau = [sum(m[r][i] * f[i] for i in range(4)) for r in range(4)]
    assert tau[0] == pytest.approx(sum(f))
    assert tau[1] == pytest.approx((f[1] + f[2] - f[0] - f[3]) * p.l_w)
    assert tau[2] == pytest.approx((f[0] + f[1] - f[2] - f[3]) * p.l_l)
    assert tau[3] == pytest.approx((f[1] - f[0] + f[3] - f[2]) * p.mu)


def test_conservation_without_drag_or_gravity():
    """A torque-free rigid body keeps its rotational energy and its angular momentum."""
    p = with_values(PlantParams(), {"drag_p": 0.0, "drag_q": 0.0, "drag_r": 0.0, "g": 0.0,
                                    "drag_x": 0.0, "drag_y": 0.0, "drag_z": 0.0,
                                    "tau_up": 0.0, "tau_down": 0.0, "I_body_x": 0.006,
                                    "eta_dot0[1]": 1.0, "eta_dot0[2]": -2.0, "eta_dot0[3]": 3.0,
                                    "vel0[1]": 0.5})
    plant = Plant(p)
    jx, jy, jz = p.inertia

    def energy_and_momentum():
        w = [plant.get(f"omega[{i}]") for i in (1, 2, 3)]
        e = 0.5 * (jx * w[0] ** 2 + jy * w[1] ** 2 + jz * w[2] ** 2)
        return e, math.sqrt((jx * w[0]) ** 2 + (jy * w[1]) ** 2 + (jz * w[2]) ** 2)

    e0, h0 = energy_and_momentum()
    run(plant, 2.0)
    e1, h1 = energy_and_momentum()
    assert e1 == pytest.approx(e0, rel=1e-8)
    assert h1 == pytest.approx(h0, rel=1e-8)
    assert plant.get("vel[1]") == pytest.approx(0.5, abs=1e-12)  # no force: constant velocity
    assert plant.get("pos[1]") == pytest.approx(1.0, abs=1e-9)


def test_thrust_saturates_between_zero_and_fmax():
    plant = Plant(with_values(PlantParams(), {"tau_up": 0.0, "tau_down": 0.0}))
    plant.u[0:4] = [10.0, -3.0, 6.0, 1.0]
    plant.step(0.0, DT)
    thrust = [plant.get(f"thrust[{i}]") for i in (1, 2, 3, 4)]
    assert thrust == [HUMMINGBIRD.f_max, 0.0, HUMMINGBIRD.f_max, 1.0]
    assert min(plant.get(f"rotor_speed[{i}]") for i in (1, 2, 3, 4)) == 0.0


def test_motor_lag_up_and_down():
    p = HUMMINGBIRD
    plant = Plant()
    plant.u[0:4] = [p.hover_thrust + 1.0] * 2 + [p.hover_thrust - 1.0] * 2
    run(plant, p.tau_up, dt=0.0005)
    assert plant.get("thrust[1]") - p.hover_thrust == pytest.approx(1 - math.exp(-1), rel=1e-6)
    run(plant, p.tau_down - p.tau_up, dt=0.0005)
    drop = p.hover_thrust - plant.get("thrust[3]")
    assert drop == pytest.approx(1 - math.exp(-1), rel=1e-6)


def test_loss_of_effectiveness_scales_thrust():
    plant = Plant()
    plant.u[0:4] = [HUMMINGBIRD.hover_thrust] * 4
    plant.u[IDX["alpha[2]"]] = 0.25
    plant.u[IDX["alpha[4]"]] = 1.0
    plant.step(0.0, DT)
    assert plant.get("thrust[2]") == pytest.approx(0.75 * HUMMINGBIRD.hover_thrust, rel=1e-12)
    assert plant.get("thrust[4]") == 0.0


def test_state_round_trip_is_bit_identical():
    a, b = Plant(), Plant()
    a.u[0:4] = [2.0, 1.5, 1.7, 1.9]
    run(a, 0.2)
    b.set_state(a.get_state())
    run(a, 0.1)
    run(b, 0.1)
    assert a.y == b.y


@pytest.mark.parametrize("name,value", [("m_body", -1.0), ("f_max", 0.0), ("f_max", 1.0),
                                        ("k_f", float("nan")), ("n_substeps", 0)])
def test_bad_parameters_are_refused(name, value):
    with pytest.raises(ParameterError) as err:
        Plant(dataclasses.replace(HUMMINGBIRD, **{name: value}))
    assert name in str(err.value)


def _reference_derivative(s, fe, h_rotor, wf, wm, p: PlantParams):
    """eqs. (1)-(7) through rigidbody's helpers, one term at a time."""
    phi, theta, psi = s[0], s[1], s[2]
    phid, thetad, psid = s[6], s[7], s[8]
    jx, jy, jz = p.inertia
    tx, ty, tz = ((fe[1] + fe[2] - fe[0] - fe[3]) * p.l_w, (fe[0] + fe[1] - fe[2] - fe[3]) * p.l_l,
                  (fe[1] - fe[0] + fe[3] - fe[2]) * p.mu)
    pr, qr, rr = body_rates(phi, theta, phid, thetad, psid)
    px, py, pz = gyro(pr, qr, rr, jx, jy, jz, h_rotor)
    w = ((tx - px - p.drag_p * pr + wm[0]) / jx, (ty - py - p.drag_q * qr + wm[1]) / jy,
         (tz - pz - p.drag_r * rr + wm[2]) / jz)
    a = hdot_omega(phi, theta, phid, thetad, psid)
    b = h_times(phi, theta, *w)
    z = body_z_axis(phi, theta, psi)
    m, thrust = p.mass, sum(fe)
    return [phid, thetad, psid, s[9], s[10], s[11], a[0] + b[0], a[1] + b[1], a[2] + b[2],
            (-thrust * z[0] - p.drag_x * s[9] + wf[0]) / m,
            (-thrust * z[1] - p.drag_y * s[10] + wf[1]) / m,
            (-thrust * z[2] - p.drag_z * s[11] + wf[2]) / m + p.g]


def test_inlined_derivative_matches_the_shared_helpers():
    """The hot-loop derivative equals the one built from rigidbody's helpers."""
    import random
    rng = random.Random(3)
    c = constants(HUMMINGBIRD).body
    for _ in range(50):
        s = ([rng.uniform(-0.8, 0.8) for _ in range(3)] + [rng.uniform(-5, 5) for _ in range(3)]
             + [rng.uniform(-6, 6) for _ in range(6)])
        args = ([rng.uniform(0, 6) for _ in range(4)], rng.uniform(-0.01, 0.01),
                [rng.uniform(-2, 2) for _ in range(3)], [rng.uniform(-0.1, 0.1) for _ in range(3)])
        assert derivative(s, *args, c) == pytest.approx(
            _reference_derivative(s, *args, HUMMINGBIRD), rel=1e-12, abs=1e-12)


def test_the_model_defaults_describe_the_default_airframe():
    """ModelParams (what controller and detector assume) is the default airframe exactly."""
    assert dataclasses.asdict(ModelParams()) == model_of(HUMMINGBIRD)
