"""The controller's parameters (:class:`ControllerParams`: the model values it inverts, its gains
and the fault mode's settings, each with its unit and range) and one set per sensor profile
(:data:`PROFILES`); the law is :mod:`.controller`, which re-exports these names."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from .airframe import HUMMINGBIRD, ModelParams
from .params import param

__all__ = ["ControllerParams", "DEFAULT_CONTROLLER", "PROFILES"]


@dataclass(frozen=True)
class ControllerParams(ModelParams):
    """Model values the controller inverts (defaults: the plant's airframe) and its gains."""

    # outer loop, eqs. (11)-(16)
    lambda_xy: float = param(1.5, "1/s", "sliding-surface slope lambda_x = lambda_y", 0.0, lo_open=True)
    lambda_z: float = param(2.0, "1/s", "sliding-surface slope lambda_z", 0.0, lo_open=True)
    rho_xy: float = param(4.0, "m/s2", "switching gain rho_x = rho_y", 0.0)
    rho_z: float = param(6.0, "m/s2", "switching gain rho_z", 0.0)
    eps_xy: float = param(1.0, "m/s", "sigmoid width epsilon_x = epsilon_y", 0.0, lo_open=True)
    eps_z: float = param(1.0, "m/s", "sigmoid width epsilon_z", 0.0, lo_open=True)
    ki_xy: float = param(1.5, "1/s2", "integral slope of the x, y sliding surfaces", 0.0)
    ki_z: float = param(3.0, "1/s2", "integral slope of the z sliding surface", 0.0)
    int_max_pos: float = param(2.0, "m/s2", "bound on the integral term of the outer loop", 0.0)
    lambda_xy_fault: float = param(1.9, "1/s", "fault mode: sliding-surface slope lambda_x = "
                                   "lambda_y", 0.0, lo_open=True)
    rho_xy_fault: float = param(8.0, "m/s2", "fault mode: switching gain rho_x = rho_y", 0.0)
    ki_xy_fault: float = param(1.9, "1/s2", "fault mode: integral slope of the x, y sliding "
                               "surfaces", 0.0)
    fault_gain_spin: float = param(15.0, "rad/s", "fault mode: the horizontal fault-mode gains "
                                   "hold up to this yaw rate", 0.0)
    fault_gain_fade: float = param(10.0, "rad/s", "fault mode: the range of yaw rate above "
                                   "fault_gain_spin over which they fade to the normal-mode ones",
                                   0.0, lo_open=True)
    tilt_max: float = param(0.6, "rad", "largest commanded tilt", 0.0, 1.4, lo_open=True)
    acc_ref_tau: float = param(1.0, "s", "time constant of the low-pass on the reference "
                               "acceleration (0: none)", 0.0, 10.0)
    tilt_rate_max: float = param(0.0, "rad/s", "largest rate of the desired roll and pitch in "
                                 "normal mode (0: no limit)", 0.0)
    # inner loop, eqs. (20)-(22)
    lambda_att: float = param(10.0, "1/s", "sliding-surface slope for roll and pitch", 0.0,
                              lo_open=True)
    lambda_yaw: float = param(3.0, "1/s", "sliding-surface slope for yaw", 0.0, lo_open=True)
    ki_att: float = param(25.0, "1/s2", "integral slope of the roll, pitch sliding surfaces", 0.0)
    ki_yaw: float = param(2.0, "1/s2", "integral slope of the yaw sliding surface", 0.0)
    int_max_att: float = param(40.0, "rad/s2", "bound on the integral term of the inner loop", 0.0)
    rho_att: float = param(80.0, "rad/s2", "switching gain for roll and pitch", 0.0)
    rho_yaw: float = param(10.0, "rad/s2", "switching gain for yaw", 0.0)
    eps_att: float = param(1.0, "rad/s", "sigmoid width for roll and pitch", 0.0, lo_open=True)
    eps_yaw: float = param(1.0, "rad/s", "sigmoid width for yaw", 0.0, lo_open=True)
    # fault mode
    fault_law: int = param(2, "", "attitude law in fault mode: 0 paper (Euler), 1 reduced "
                           "attitude, 2 two-rotor LQR on the thrust axis", 0, 2, type="Integer")
    lambda_red: float = param(10.0, "1/s", "reduced attitude: tilt-error decay rate", 0.0,
                              lo_open=True)
    rho_red: float = param(80.0, "rad/s2", "reduced attitude: switching gain", 0.0)
    eps_red: float = param(1.0, "rad/s", "reduced attitude: sigmoid width", 0.0, lo_open=True)
    latency_comp: int = param(0, "", "fault mode: sensor latency the two-rotor law predicts its "
                              "state over (a 40 rad/s spin turns the body 0.4 rad in 10 ms), "
                              "communication steps", 0, 1000, type="Integer")
    recover: float = param(0.5, "1", "fault mode: an isolated rotor stays isolated while its "
                           "estimate, low-passed over give_up_tau, is at or above this, even "
                           "when the detector's decision clears (as Table 1 clears a partial "
                           "loss)", 0.0, 1.0)
    give_up_tau: float = param(0.1, "s", "time constant of the low-pass on the isolated "
                               "rotor's estimate that decides giving it up for good", 0.0, 10.0)
    give_up: float = param(0.9, "1", "fault mode: an isolated rotor whose estimated loss of "
                           "effectiveness alpha_hat is below this keeps flying on what is left; "
                           "at or above it, it is not flown (two-rotor flight), for good once the "
                           "estimate low-passed over give_up_tau is there", 0.0, 1.0)
    fault_vertical_weight: float = param(3.0, "1", "fault mode: weight of the vertical force "
                                         "error against the horizontal one in the least-squares "
                                         "choice of the collective thrust (0: the vertical force "
                                         "first, up to 60 deg of tilt)", 0.0)
    alarm_yaw_release: int = param(1, "", "normal mode: while the detector's decision is up "
                                   "and no rotor is isolated yet, no yaw torque is commanded (1) "
                                   "or the yaw loop flies on (0)", 0, 1, type="Integer")
    alarm_lowering: float = param(0.03, "s", "normal mode: for this long after the detector's "
                                  "decision goes up with no rotor isolated, the attitude torques "
                                  "are given by lowering rotors only (0: off)", 0.0, 1.0)
    probe_thrust: float = param(0.5, "N", "fault mode: thrust command of an isolated rotor that "
                                "is not flown (its estimate at or above give_up) until it is "
                                "given up for good, so that the detector's estimate of it keeps "
                                "being informed (0: commanded to zero)", 0.0)
    tau_up: float = param(HUMMINGBIRD.tau_up, "s", "motor time constant, thrust rising, of the "
                          "controller's rotor model (0: none)", 0.0)
    tau_down: float = param(HUMMINGBIRD.tau_down, "s", "motor time constant, thrust falling, of "
                            "the controller's rotor model (0: none)", 0.0)
    tilt_max_fault: float = param(0.7, "rad", "largest commanded tilt in fault mode", 0.0, 1.4,
                                  lo_open=True)
    # measurement filter of the outer loop (0: the measurement as it is)
    vel_filter_tau: float = param(0.02, "s", "time constant of the low-pass on the measured "
                                  "velocity (0: none)", 0.0, 10.0)
    pos_filter_tau: float = param(0.0, "s", "time constant of the complementary filter on the "
                                  "measured position, the filtered velocity between (0: none)",
                                  0.0, 100.0)
    rate_filter_tau: float = param(0.0, "s", "time constant of the low-pass on the angular rates "
                                   "of the inner loop (Euler rates and body rates)", 0.0, 1.0)


DEFAULT_CONTROLLER = ControllerParams()
#: the controller for each sensor profile (``ssp/controller_<name>.ssv``): without noise the
#: measurement as it is; with motion capture a 20 ms low-pass on the velocity (it halves the
#: command jitter of a hover); outdoors (0.3 m of position noise) the outer loop flies on a
#: filtered position and velocity
PROFILES = {
    "ideal": dataclasses.replace(DEFAULT_CONTROLLER, vel_filter_tau=0.0),
    "mocap": DEFAULT_CONTROLLER,
    "outdoor": dataclasses.replace(DEFAULT_CONTROLLER, vel_filter_tau=0.05, pos_filter_tau=1.0),
}
