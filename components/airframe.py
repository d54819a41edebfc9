"""The airframe: the plant's physical parameters, and the model of it the controller and the
detector assume.

Default airframe (:data:`HUMMINGBIRD`): an AscTec Hummingbird-class quadrotor in the paper's X
layout, with the values of the RotorS simulator's ``hummingbird.xacro`` (F. Furrer et al.,
"RotorS - A Modular Gazebo MAV Simulator Framework", Robot Operating System (ROS), Springer 2016):
body mass 0.68 kg, rotor mass 0.009 kg, body inertia diag(0.007, 0.007, 0.012) kg m^2, arm 0.17 m
("+" layout; 0.17 sin 45 deg = 0.1202 m in the X layout), thrust coefficient 8.54858e-6
N/(rad/s)^2, largest rotor speed 838 rad/s (f_max = 6 N), moment constant 0.016 m, motor time
constants 0.0125 s rising and 0.025 s falling, rotor drag 8.06428e-5 N s/m per rad/s (0.146 N s/m
at hover). Propeller spin inertia 7.67e-6 kg m^2: a cuboid of 0.1 m x 0.015 m and 0.009 kg.
Yaw damping 2.75e-3 N m s/rad as in reproductions of M. W. Mueller and R. D'Andrea, "Stability and
control of a quadrocopter despite the complete loss of one, two, or three propellers", ICRA 2014;
roll and pitch damping are not published and take the yaw value.

Consequences (asserted in the tests): hover thrust m g / 4 = 1.756 N per rotor (29 % of f_max);
after a total loss the two rotors beside the lost one carry m g / 2 = 3.51 N each, and the body
spins up to mu m g / yaw damping = 41 rad/s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .interface import Var, vector
from .params import param

__all__ = ["PlantParams", "ModelParams", "HUMMINGBIRD", "STATE_NAMES", "state_vars", "model_of",
           "motor_lag"]

#: the 12 states of eq. (31), in order
STATE_NAMES = ("phi", "theta", "psi", "x", "y", "z",
               "phi_dot", "theta_dot", "psi_dot", "x_dot", "y_dot", "z_dot")


def state_vars(kind: str = "", prefix: str = "") -> tuple[Var, ...]:
    """The 12 variables of the state of eq. (31) as the FMI names ``eta[1..3]``, ``pos[1..3]``,
    ``eta_dot[1..3]``, ``vel[1..3]`` (each after ``prefix``); ``kind`` ("measured", ...) starts
    each description."""
    k = f"{kind} " if kind else ""
    return (vector(prefix + "eta", 3, "rad", k + "Euler angle {i} (phi, theta, psi)")
            + vector(prefix + "pos", 3, "m", k + "position, NED component {i}")
            + vector(prefix + "eta_dot", 3, "rad/s", k + "Euler rate {i}")
            + vector(prefix + "vel", 3, "m/s", k + "velocity, NED component {i}"))


@dataclass(frozen=True)
class PlantParams:
    """The airframe as it is, and the plant's initial state and integration."""

    m_body: float = param(0.68, "kg", "body mass without rotors", 0.0, None, lo_open=True)
    m_rotor: float = param(0.009, "kg", "mass of one rotor, m_p", 0.0)
    I_body_x: float = param(0.007, "kg.m2", "body inertia about x without rotors", 0.0, lo_open=True)
    I_body_y: float = param(0.007, "kg.m2", "body inertia about y without rotors", 0.0, lo_open=True)
    I_body_z: float = param(0.012, "kg.m2", "body inertia about z without rotors", 0.0, lo_open=True)
    I_rotor: float = param(7.67e-6, "kg.m2", "propeller inertia about its spin axis, I_p", 0.0)
    l_w: float = param(0.1202, "m", "lateral rotor offset from the centre, l_w", 0.0, lo_open=True)
    l_l: float = param(0.1202, "m", "longitudinal rotor offset from the centre, l_l", 0.0,
                       lo_open=True)
    k_f: float = param(8.54858e-6, "N/(rad/s)2", "thrust coefficient, f = k_f Omega^2", 0.0,
                       lo_open=True)
    mu: float = param(0.016, "m", "torque-to-thrust ratio of a rotor, mu", 0.0)
    f_max: float = param(6.0, "N", "largest thrust of one rotor", 0.0, lo_open=True)
    tau_up: float = param(0.0125, "s", "motor time constant, thrust rising (0: no lag)", 0.0)
    tau_down: float = param(0.025, "s", "motor time constant, thrust falling (0: no lag)", 0.0)
    drag_x: float = param(0.146, "N.s/m", "translational drag, delta_x", 0.0)
    drag_y: float = param(0.146, "N.s/m", "translational drag, delta_y", 0.0)
    drag_z: float = param(0.146, "N.s/m", "translational drag, delta_z", 0.0)
    drag_p: float = param(2.75e-3, "N.m.s/rad", "rotational damping about body x", 0.0)
    drag_q: float = param(2.75e-3, "N.m.s/rad", "rotational damping about body y", 0.0)
    drag_r: float = param(2.75e-3, "N.m.s/rad", "rotational damping about body z (yaw)", 0.0)
    g: float = param(9.81, "m/s2", "gravitational acceleration", 0.0)
    eta0: tuple = param((0.0, 0.0, 0.0), "rad", "initial Euler angles (phi, theta, psi)",
                        -math.pi, math.pi)
    pos0: tuple = param((0.0, 0.0, -2.0), "m", "initial position, NED", -1e4, 1e4)
    eta_dot0: tuple = param((0.0, 0.0, 0.0), "rad/s", "initial Euler rates", -100.0, 100.0)
    vel0: tuple = param((0.0, 0.0, 0.0), "m/s", "initial velocity, NED", -100.0, 100.0)
    n_substeps: int = param(1, "", "RK4 steps per communication step", 1, 1000, type="Integer")

    @property
    def mass(self) -> float:
        """Total mass m, kg."""
        return self.m_body + 4.0 * self.m_rotor

    @property
    def inertia(self) -> tuple[float, float, float]:
        """Total diagonal inertia J, kg m^2: body + rotor point masses + rotor spin inertia."""
        mp, lw, ll = self.m_rotor, self.l_w, self.l_l
        return (self.I_body_x + 4.0 * mp * lw * lw,
                self.I_body_y + 4.0 * mp * ll * ll,
                self.I_body_z + 4.0 * mp * (lw * lw + ll * ll) + 4.0 * self.I_rotor)

    @property
    def hover_thrust(self) -> float:
        """Thrust of one rotor in hover, N."""
        return self.mass * self.g / 4.0

    @property
    def omega_max(self) -> float:
        """Rotor speed at f_max, rad/s."""
        return math.sqrt(self.f_max / self.k_f)


#: the default airframe (see the module docstring)
HUMMINGBIRD = PlantParams()
_J = HUMMINGBIRD.inertia


@dataclass(frozen=True)
class ModelParams:
    """The airframe as the controller and the detector model it (defaults: :data:`HUMMINGBIRD`),
    the first fields of their parameter sets; a quantity has the plant's name where it is the
    same one (the model has the total mass and inertia where the plant has its parts)."""

    mass: float = param(HUMMINGBIRD.mass, "kg", "total mass m", 0.0, lo_open=True)
    J_x: float = param(_J[0], "kg.m2", "total inertia about body x", 0.0, lo_open=True)
    J_y: float = param(_J[1], "kg.m2", "total inertia about body y", 0.0, lo_open=True)
    J_z: float = param(_J[2], "kg.m2", "total inertia about body z", 0.0, lo_open=True)
    l_w: float = param(HUMMINGBIRD.l_w, "m", "lateral rotor offset l_w", 0.0, lo_open=True)
    l_l: float = param(HUMMINGBIRD.l_l, "m", "longitudinal rotor offset l_l", 0.0, lo_open=True)
    mu: float = param(HUMMINGBIRD.mu, "m", "torque-to-thrust ratio mu", 0.0, lo_open=True)
    f_max: float = param(HUMMINGBIRD.f_max, "N", "largest thrust of one rotor", 0.0, lo_open=True)
    k_f: float = param(HUMMINGBIRD.k_f, "N/(rad/s)2", "thrust coefficient", 0.0, lo_open=True)
    I_rotor: float = param(HUMMINGBIRD.I_rotor, "kg.m2", "propeller spin inertia", 0.0)
    g: float = param(HUMMINGBIRD.g, "m/s2", "gravitational acceleration", 0.0)
    drag_x: float = param(HUMMINGBIRD.drag_x, "N.s/m", "translational drag, delta_x", 0.0)
    drag_y: float = param(HUMMINGBIRD.drag_y, "N.s/m", "translational drag, delta_y", 0.0)
    drag_z: float = param(HUMMINGBIRD.drag_z, "N.s/m", "translational drag, delta_z", 0.0)
    drag_p: float = param(HUMMINGBIRD.drag_p, "N.m.s/rad", "rotational damping about body x", 0.0)
    drag_q: float = param(HUMMINGBIRD.drag_q, "N.m.s/rad", "rotational damping about body y", 0.0)
    drag_r: float = param(HUMMINGBIRD.drag_r, "N.m.s/rad", "rotational damping, yaw", 0.0)

    @property
    def inertia(self) -> tuple[float, float, float]:
        """Total diagonal inertia J, kg m^2."""
        return (self.J_x, self.J_y, self.J_z)


def model_of(p: PlantParams) -> dict:
    """The :class:`ModelParams` values (by field name) that describe the airframe ``p`` exactly:
    what a controller or detector should be told about that plant."""
    jx, jy, jz = p.inertia
    return {"mass": p.mass, "J_x": jx, "J_y": jy, "J_z": jz, "l_w": p.l_w, "l_l": p.l_l,
            "mu": p.mu, "f_max": p.f_max, "k_f": p.k_f, "I_rotor": p.I_rotor, "g": p.g,
            "drag_x": p.drag_x, "drag_y": p.drag_y, "drag_z": p.drag_z, "drag_p": p.drag_p,
            "drag_q": p.drag_q, "drag_r": p.drag_r}


def motor_lag(f: float, cmd: float, tau_up: float, tau_down: float, dt: float) -> float:
    """The thrust, N, of a rotor giving f and commanded cmd (held), dt seconds later: the
    motor's first-order lag with the time constant tau_up rising and tau_down falling (0: no
    lag), solved exactly."""
    tau = tau_up if cmd > f else tau_down
    return cmd if tau <= 0.0 else cmd + (f - cmd) * math.exp(-dt / tau)
