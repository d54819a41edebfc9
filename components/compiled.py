"""The components' compiled twins: pure dynamics functions written out a second time in C
(``components/_native.c``; the controller's in ``_native_controller.c`` and
``_native_fault_laws.c``), operation for operation, so that they return the very same doubles
as the Python (tests/test_native.py and tests/test_native_controller.py compare them bit for
bit).

The package's installation builds them where a C compiler is (pyproject.toml, ext-modules), and
the FMUs ship them beside the Python; where they are missing (no compiler, another platform) the
import fails and every component runs its Python. The Python stays the reference: the equations
are read there. ``QUADFDI_NATIVE=0`` in the environment makes the components step their Python
even where the twins are built (to measure them, or to rule them out).

* ``plant_advance``: :func:`.plant.advance`;
* ``detector_observe``: the observers and estimates of :meth:`.detector.FaultDetector.step`
  (eqs. 33, 40-42), without the command delay and the decision;
* ``detector_bounds``: the moving windows and adaptive bounds of eqs. (38)-(39), Flag1 and
  Flag2 (:meth:`.detector.FaultDetector._bounds`), on the :class:`.decision.Window` objects;
* ``sensors_step``: the channel loop of :meth:`.sensors.Sensors.step` (latency buffers, bias
  drift, white noise), with CPython's ``random.Random.gauss`` written out in C on each
  generator's own ``random()``. Python's ``random`` module is part of the interpreter, not of
  this project, so the twin is used only where it agrees with the running interpreter's
  ``gauss``, checked at import on 64 draws and the generator's state (:data:`GAUSS_AGREES`);
* ``controller_step``: the whole of :meth:`.controller.Controller.step` (the filters, the
  desired force, normal mode with the alarm's yaw release and lowering and the tilt-rate
  limit, the fault modes of every ``fault_law`` with their allocations, the step's tail), on
  the controller's state passed in (its lists ``y``, ``integ``, ``_err`` and ``motors``
  changed in place, the rest returned), with the constants of :func:`controller_constants`.
  It returns None, having changed nothing, for a step it does not take (an input that is not a
  finite float or an int within 2**53, not their subclasses, a step where the Python would
  raise): the Python takes that step on the same state, so the two can alternate.
  ``math.hypot`` is called in Python (CPython 3.11's is its own algorithm, not libm's).
"""
from __future__ import annotations

import os
import random

try:
    from . import _native as twins
except ImportError:  # built without a C compiler, or another platform's FMU
    twins = None

#: whether the components step with their compiled twins
NATIVE = twins is not None and os.environ.get("QUADFDI_NATIVE", "1") != "0"


# --- what the twins take: each component's constants flattened once, at its construction --------
def plant_constants(pc) -> tuple:
    """``plant_advance``'s constants from :class:`.plant.PlantConstants` ``pc``: the body's 15
    constants, then f_max, tau_up, tau_down, lag (1.0 / 0.0), n_substeps."""
    m = pc.motors
    return (*pc.body, m.f_max, m.tau_up, m.tau_down, 1.0 if m.lag else 0.0,
            float(m.n_substeps))


def detector_constants(p, c, rotor_k) -> tuple:
    """``detector_observe``'s constants from the detector's parameters ``p``, its model's
    :class:`.rigidbody.BodyConstants` ``c`` and the rotors' (roll, pitch, yaw) torque factors:
    the 15 body constants, f_max, tau_up, tau_down, w_translation, rho_alpha, f_norm, then the
    four rotors' factors."""
    return (*c, p.f_max, p.tau_up, p.tau_down, p.w_translation, p.rho_alpha, p.f_norm,
            *(k for rotor in rotor_k for k in rotor))


def sparse_rows(rows) -> tuple:
    """A matrix's rows as the detector keeps them (``(row, ((col, value), ...))`` each) for
    ``detector_observe``: the number of rows, then per row its index, its number of entries and
    (column, value) for each."""
    flat = [float(len(rows))]
    for i, row in rows:
        flat += [float(i), float(len(row))]
        for j, v in row:
            flat += [float(j), v]
    return tuple(flat)


def bounds_gains(monitored, p, k3u, k3l) -> tuple:
    """``detector_bounds``' gains of eqs. (38)-(39): per monitored residue its index, K_u1,
    K_u2, K_l1, K_l2 and the noise floors k3u, k3l."""
    return tuple(float(v) for i in monitored
                 for v in (i, p.K_u1[i], p.K_u2[i], p.K_l1[i], p.K_l2[i], k3u[i], k3l[i]))


#: the controller's parameters controller_step reads, in the order of _native_controller.c
CONTROLLER_PARAMS = (
    "mass", "g", "drag_x", "drag_y", "drag_z", "drag_p", "drag_q", "drag_r", "J_x", "J_y", "J_z",
    "I_rotor", "k_f", "f_max", "lambda_xy", "lambda_z", "rho_xy", "rho_z", "eps_xy", "eps_z",
    "ki_xy", "ki_z", "int_max_pos", "lambda_xy_fault", "rho_xy_fault", "ki_xy_fault",
    "fault_gain_spin", "fault_gain_fade", "tilt_max", "tilt_max_fault", "tilt_rate_max",
    "lambda_att", "lambda_yaw", "ki_att", "ki_yaw", "int_max_att", "rho_att", "rho_yaw", "eps_att",
    "eps_yaw", "fault_law", "recover", "give_up", "fault_vertical_weight", "alarm_yaw_release",
    "alarm_lowering", "probe_thrust", "latency_comp", "lambda_red", "rho_red", "eps_red")
_CONTROLLER_INTS = ("fault_law", "alarm_yaw_release", "latency_comp")


def controller_constants(p, minv, minv3, pairs, inputs, outputs):
    """``controller_step``'s constants, as native doubles (bytes): their count, the parameters
    :data:`CONTROLLER_PARAMS` of ``p``, the inverse mixers of :func:`.allocation.inverse_mixers`
    ``minv`` (4 x 4), the rotor pairs of :func:`.allocation.pair_axes` (4 x 7), the offsets of
    the inputs (eta, pos, eta_dot, vel, pos_ref, vel_ref, acc_ref, yaw_ref, fault, rotor,
    alpha_hat) and of the outputs (thrust_cmd, mode, eta_des), per lost rotor the three kept
    and their 3 x 3 inverse of ``minv3``, then the two-rotor gain tables GAINS[1], GAINS[-1],
    DEGRADED[1], DEGRADED[-1] (:mod:`.controller_gains`; each its rows, its columns, the rows).
    None where a parameter is not of its type (a Real given as an int passes through the
    Python's outputs as an int: the twin would not)."""
    from array import array

    from .controller_gains import DEGRADED, GAINS

    values = []
    for name in CONTROLLER_PARAMS:
        v = getattr(p, name)
        if type(v) is not (int if name in _CONTROLLER_INTS else float):
            return None
        values.append(float(v))
    values += [v for row in minv for v in row] + [float(v) for pair in pairs for v in pair]
    values += [float(getattr(inputs, name)) for name in (
        "eta", "pos", "eta_dot", "vel", "pos_ref", "vel_ref", "acc_ref", "yaw_ref", "fault",
        "rotor", "alpha_hat")]
    values += [float(outputs.thrust_cmd), float(outputs.mode), float(outputs.eta_des)]
    for keep, mi in minv3:
        values += [float(i) for i in keep] + [v for row in mi for v in row]
    for table in (GAINS[1.0], GAINS[-1.0], DEGRADED[1.0], DEGRADED[-1.0]):
        values += [float(len(table)), float(len(table[0]))] + [v for row in table for v in row]
    return array("d", [float(len(values) + 1)] + values).tobytes()


def _gauss_agrees() -> bool:
    """The twin's Gaussian draws and generator state against this interpreter's
    ``random.Random.gauss(0.0, 1.0)``, bit for bit."""
    import struct

    mine, theirs = random.Random(20261221), random.Random(20261221)
    for _ in range(64):
        if struct.pack("<d", twins.gauss(mine)) != struct.pack("<d", theirs.gauss(0.0, 1.0)):
            return False
    return mine.getstate() == theirs.getstate()


#: whether the twin's Gaussian draws are this interpreter's (the sensors step with their twin
#: where NATIVE and this hold)
GAUSS_AGREES = twins is not None and _gauss_agrees()
