"""Design-time computation of the detector's observer gain L and Lyapunov matrix Xi, and of the
controller's fault-mode LQR gains.

The controller's (:func:`fault_gains`): the two-rotor attitude model :func:`fault_model` at each
yaw rate of :data:`FAULT_RATE_GRID`, ``control.lqr`` with :data:`FAULT_WEIGHTS`; the rates the
body passes through as it spins up after the loss take the finite-horizon LQR along that spin-up
instead (:func:`spin_up_gains`); written into ``components/controller_gains.py`` (docs/design.md,
controller deviation 2).

The detector's: run ``quadfdi design`` after changing the airframe or the poles: it linearizes the observer
model at hover, places the poles of A_lin - L C with python-control (``control.place``), solves
A_o^T Xi + Xi A_o = -Q (``control.lyap``), and writes the values into
``components/detector_gains.py``, so that nothing at run time (and no FMU) needs python-control,
and into the detector's SSP parameter set ``ssp/detector.ssv`` (the DetectorParams defaults with
these L and Xi, written by :mod:`.system.parameter_sets`).

The gain acts on the attitude and position errors only (its rate columns are zero): it is placed
for the output matrix C_m = [I_6 0]. With C = I (eq. 32) the product L C equals L_m C_m, so the
eigenvalues of A_lin - L C are the requested poles. Had the rate columns been used, pole placement
may cancel A's integrator chain (L = A + diag(p)) and the monitored residues of phi, theta, x, y,
z (Table 2) would no longer see a fault at all; this way each of them is a second-order response
to the unmodelled acceleration.
"""
from __future__ import annotations

import math
import subprocess
import sys
import warnings
from pathlib import Path

from ..components import detector as _detector
from ..components.rigidbody import body_constants
from .paths import SYSTEM_DIR

__all__ = ["FAULT_WEIGHTS", "FAULT_RATE_GRID", "SPIN_UP_END", "fault_model", "fault_gains",
           "spin_up", "spin_up_gains", "POLES", "DEFAULT_PROFILE", "DESIGN_STEP", "ROTATION",
           "TRANSLATION", "pole_list", "linearize_hover", "design_gains", "noise_gains",
           "gains_text", "write_gains_module", "create_command_parser"]

#: the communication step the noise gains are computed for, s
DESIGN_STEP = 0.001
#: the state indices of the two blocks of eq. (31): rotation (phi, theta, psi and their rates)
#: and translation (x, y, z and their rates). At hover A_lin is block triangular (attitude
#: drives the translation, not the other way round), so poles placed per block are the poles
#: of the whole observer.
ROTATION = (0, 1, 2, 6, 7, 8)
TRANSLATION = (3, 4, 5, 9, 10, 11)
#: observer poles per detector profile, 1/s: for each block, the three angle (position) channel
#: poles and the three rate channel poles. ``ideal``: the noise-free design (fast: a total loss
#: is found in about 20 ms). ``mocap``: slower attitude poles, so that the rate residues are not
#: dominated by angle noise the gain injects (see docs/design.md). ``outdoor``: the translation
#: block slow as well, so that 0.3 m of position noise does not reach the velocity estimate.
POLES = {
    "ideal": {"rotation": (-80.0, -120.0), "translation": (-80.0, -120.0)},
    "mocap": {"rotation": (-60.0, -90.0), "translation": (-60.0, -90.0)},
    "outdoor": {"rotation": (-60.0, -90.0), "translation": (-2.0, -3.0)},
}
#: the profile whose gains are the detector's defaults
DEFAULT_PROFILE = "mocap"


#: weights of the two-rotor attitude LQR of the controller's fault mode (``fault_law`` 2): state
#: (n_a, n_b, omega_a, omega_b, T_b, T_a): the desired thrust axis in body coordinates, the body
#: rates along the rotor-pair axes a and b, and the torques the rotors give about b (the pair's
#: differential, behind the motor lag) and about a (the opposite rotor, decaying after it is
#: switched off); inputs (tau_a, u_b), N m. tau_a is what the rotor opposite the lost one would
#: give: it is not flown (two-rotor flight), and its weight only keeps the gains bounded where the
#: gyroscopic coupling that makes the pair alone sufficient passes through zero (docs/design.md).
FAULT_WEIGHTS = {"axis": 20.0, "rate": 0.002, "torque": 0.0, "pair": 0.5, "opposite": 1.0e4}
#: the yaw rates r the fault-mode gains are tabulated at, rad/s: dense around hover spin-up,
#: where the coupling (J_z - J_t) r + h changes sign, out to beyond the steady spin of two-rotor
#: flight (mu m g / drag_r, about 41 rad/s for the default airframe)
FAULT_RATE_GRID = tuple(sorted({round(s * 60.0 * math.sinh(2.5 * k / 40) / math.sinh(2.5), 6) + 0.0
                                for k in range(41) for s in (-1.0, 1.0)}))


def fault_model(r: float, h: float, jt: float, jz: float, tau_m: float, tau_o: float):
    """(A, B) of the rotation about the thrust axis in two-rotor flight, linearized at the
    desired axis with the yaw rate ``r`` held: n_dot = n x omega (a world-fixed vector seen from
    the spinning body, n_z = 1); J_t omega_dot = T - c z x omega with the gyroscopic coupling
    c = (J_z - J_t) r + h of eq. (7) (h: the rotors' spin momentum); the pair's torque T_b
    follows its command u_b with the motor time constant ``tau_m``, the opposite rotor's T_a
    decays with ``tau_o``."""
    import numpy as np

    c = (jz - jt) * r + h
    a = np.array([[0.0, r, 0.0, -1.0, 0.0, 0.0],
                  [-r, 0.0, 1.0, 0.0, 0.0, 0.0],
                  [0.0, 0.0, 0.0, -c / jt, 0.0, 1.0 / jt],
                  [0.0, 0.0, c / jt, 0.0, 1.0 / jt, 0.0],
                  [0.0, 0.0, 0.0, 0.0, -1.0 / tau_m, 0.0],
                  [0.0, 0.0, 0.0, 0.0, 0.0, -1.0 / tau_o]])
    b = np.array([[0.0, 0.0], [0.0, 0.0], [1.0 / jt, 0.0], [0.0, 0.0], [0.0, 1.0 / tau_m],
                  [0.0, 0.0]])
    return a, b


#: the same LQR for a rotor isolated with some effectiveness left (its estimate below the
#: controller's ``give_up``): the lost rotor and the one opposite give the torque about a
#: between them (each can only push, but one of them pushes either way), as cheap as the pair's
DEGRADED_WEIGHTS = dict(FAULT_WEIGHTS, opposite=1.0)


def fault_gains(params=None, weights: dict | None = None, grid=FAULT_RATE_GRID,
                both: bool = False, spin_up: bool = False) -> dict:
    """The u_b row of the LQR gain (``control.lqr``) of :func:`fault_model` at each yaw rate
    of ``grid``, for either spin direction of the lost rotor: ``{yaw sign: ((r, k_1, ... k_6),
    ...)}`` with u_b = -(k . x); ``both``: the u_a row follows (k_7 .. k_12). h is the two remaining rotors' momentum in a two-rotor hover,
    I_p sqrt(m g / (2 k_f)) each, with the sign of the lost rotor's yaw reaction (they spin the
    other way, and h counts a rotor's momentum against its reaction); the pair's motor time
    constant is the mean of the rising and falling ones (one rotor of the pair speeds up while
    the other slows down).

    ``spin_up``: the rows from r = 0 up to (not including) :data:`SPIN_UP_END` of the steady spin
    in the direction the body spins up (against the lost rotor's yaw reaction) are the gains of
    the finite-horizon LQR along that spin-up instead (:func:`spin_up_gains`)."""
    import control
    import numpy as np

    from ..components.controller import DEFAULT_CONTROLLER

    p = params or DEFAULT_CONTROLLER
    w = dict(FAULT_WEIGHTS, **(weights or {}))
    jt = 0.5 * (p.J_x + p.J_y)
    h_hover = 2.0 * p.I_rotor * math.sqrt(p.mass * p.g / (2.0 * p.k_f))
    tau_m = max(0.5 * (p.tau_up + p.tau_down), 1e-3)
    tau_o = max(p.tau_down, 1e-3)
    q = np.diag([w["axis"], w["axis"], w["rate"], w["rate"], w["torque"], w["torque"]])
    rw = np.diag([w["opposite"], w["pair"]])
    out = {}
    for sign in (1.0, -1.0):
        rows = []
        for r in grid:
            a, b = fault_model(r, sign * h_hover, jt, p.J_z, tau_m, tau_o)
            k, _, _ = control.lqr(a, b, q, rw)
            k = np.asarray(k)
            rows.append((float(r),) + tuple(float(v) for v in k[1])
                        + (tuple(float(v) for v in k[0]) if both else ()))
        if spin_up:
            tv = spin_up_gains(p, sign, [row[0] for row in rows], q, rw, h_hover, jt, tau_m,
                               tau_o)
            rows = [(row[0],) + tuple(float(v) for v in tv[row[0]][1])
                    + (tuple(float(v) for v in tv[row[0]][0]) if both else ())
                    if row[0] in tv else row for row in rows]
        out[sign] = tuple(rows)
    return out


#: where the spin-up gains of :func:`fault_gains` end and the frozen-rate LQR takes over: this
#: fraction of the steady two-rotor spin mu m g / drag_r
SPIN_UP_END = 0.75


def spin_up(p, sign: float):
    """The yaw rate of the spin-up after a rotor is lost, as the fault-mode design assumes it:
    ``(r_of_t, t_of_r, r_end)``. The two remaining rotors carry the weight, their reaction
    torque mu m g turns the body against the lost rotor's yaw reaction ``sign`` and the drag
    drag_r r opposes it: J_z r_dot = -sign mu m g - drag_r r from rest (eq. 7 about z), so
    r(t) = r_s (1 - exp(-t drag_r / J_z)) towards the steady spin r_s = -sign mu m g / drag_r;
    without drag, r grows at mu m g / J_z. r_end is :data:`SPIN_UP_END` of r_s (30 rad/s
    without drag)."""
    acc = p.mu * p.mass * p.g / p.J_z
    d = -sign
    if p.drag_r > 0.0:
        r_s = p.mu * p.mass * p.g / p.drag_r
        tc = p.J_z / p.drag_r
        return (lambda t: d * r_s * -math.expm1(-t / tc),
                lambda r: -tc * math.log1p(-abs(r) / r_s), d * SPIN_UP_END * r_s)
    return (lambda t: d * acc * t, lambda r: abs(r) / acc, d * 30.0)


def spin_up_gains(p, sign: float, rates, q, rw, h: float, jt: float, tau_m: float,
                  tau_o: float) -> dict:
    """``{r: K}`` (K the 2 x 6 gain, rows u_a, u_b) of the finite-horizon LQR along the
    spin-up of :func:`spin_up`, for the ``rates`` from 0 up to its end in the direction of the
    spin. The model of :func:`fault_model` is time-varying along r(t): the Riccati equation
    -P_dot = A(t)^T P + P A(t) - P B R^-1 B^T P + Q is integrated backwards (``scipy``,
    Radau) from the frozen-rate solution at r_end, and each rate takes the gain R^-1 B^T P at
    the time the spin-up passes it. The frozen-rate gains hold the gyroscopic coupling
    c = (J_z - J_t) r + h where it is; along the spin-up it passes through zero within about
    0.2 s of the loss and grows after, and these gains spend the pair's torque knowing that
    (docs/design.md, controller deviation 2)."""
    import control
    import numpy as np
    from scipy.integrate import solve_ivp

    r_of_t, t_of_r, r_end = spin_up(p, sign)
    h = sign * h
    t_end = t_of_r(r_end)
    a_end, b = fault_model(r_end, h, jt, p.J_z, tau_m, tau_o)
    _, p_end, _ = control.lqr(a_end, b, q, rw)
    rinv_bt = np.linalg.solve(rw, b.T)
    bri = b @ rinv_bt

    def backwards(s, y):  # s = t_end - t
        a, _ = fault_model(r_of_t(t_end - s), h, jt, p.J_z, tau_m, tau_o)
        pm = y.reshape(6, 6)
        dp = a.T @ pm + pm @ a - pm @ bri @ pm + q
        return (0.5 * (dp + dp.T)).ravel()

    chosen = sorted({float(r) for r in rates if 0.0 <= r * (-sign) < abs(r_end)},
                    key=abs, reverse=True)
    s_eval = [t_end - t_of_r(r) for r in chosen]
    sol = solve_ivp(backwards, (0.0, t_end), np.asarray(p_end).ravel(), method="Radau",
                    t_eval=s_eval, rtol=1e-9, atol=1e-12)
    if not sol.success:
        raise RuntimeError(f"spin-up Riccati integration failed: {sol.message}")
    return {r: rinv_bt @ y.reshape(6, 6) for r, y in zip(chosen, sol.y.T)}


def pole_list(poles: dict) -> list[float]:
    """The 12 poles of a :data:`POLES` entry, rotation block first."""
    (ra, rr), (ta, tr) = poles["rotation"], poles["translation"]
    return [ra] * 3 + [rr] * 3 + [ta] * 3 + [tr] * 3


def linearize_hover(params=None, eps: float = 1e-6):
    """A_lin = d(A x + h(x) + B(x) Lambda F)/dx at hover, by central differences of the observer
    model of :mod:`..components.detector` (so the linearization is of the very model it runs)."""
    import numpy as np

    p = params or _detector.DEFAULT_DETECTOR
    c = body_constants(p)
    x0 = [0.0] * 12
    hover = [p.mass * p.g / 4.0] * 4
    a = np.zeros((12, 12))
    for j in range(12):
        xp, xm = list(x0), list(x0)
        xp[j] += eps
        xm[j] -= eps
        fp = _detector.model_derivative(xp, xp, hover, (0.0,) * 4, c)
        fm = _detector.model_derivative(xm, xm, hover, (0.0,) * 4, c)
        a[:, j] = (np.array(fp) - np.array(fm)) / (2.0 * eps)
    return a


def design_gains(params=None, poles: dict | None = None):
    """(L, Xi, A_lin) as numpy arrays for the given detector parameters and :data:`POLES`
    entry (default: the default profile's).

    Per block, ``control.place`` places the poles of A_b - L_b C_b with C_b = [I_3 0] (the gain
    acts on the angle and position errors; its rate columns are zero); L is the two blocks'
    gains, so eig(A_lin - L) are the requested poles."""
    import control
    import numpy as np

    poles = poles or POLES[DEFAULT_PROFILE]
    a = linearize_hover(params)
    gain = np.zeros((12, 12))
    cm = np.hstack([np.eye(3), np.zeros((3, 3))])
    for block, idx in (("rotation", ROTATION), ("translation", TRANSLATION)):
        pa, pr = poles[block]
        ab = a[np.ix_(idx, idx)]
        with warnings.catch_warnings():
            # the YT iteration reports non-convergence for repeated poles even when it places them
            warnings.simplefilter("ignore", UserWarning)
            lb = control.place(ab.T, cm.T, [pa] * 3 + [pr] * 3).T
        gain[np.ix_(idx, idx[:3])] = lb
    a_o = a - gain
    xi = control.lyap(a_o.T, np.eye(12))
    return gain, xi, a


def noise_gains(a_lin, gain, dt: float = DESIGN_STEP):
    """NOISE[i][j]: the variance of residue i of observer 1 that white measurement noise of unit
    variance on channel j adds through the estimate (r = v - e, e the estimate's error).

    The observer's update is x_hat+ = x_hat + Q (A_lin x_hat + L (y - x_hat)) with
    Q = dt I + dt^2/2 E (E moves the rate rows onto the angle and position rows: the second-order
    update of :meth:`..components.detector.FaultDetector._observe`); so the error follows
    e+ = Phi e + Gamma v with Phi = I + Q (A_lin - L), Gamma = Q L, and its covariance solves the
    discrete Lyapunov equation P = Phi P Phi^T + Gamma S Gamma^T (``scipy.linalg``)."""
    import numpy as np
    from scipy.linalg import solve_discrete_lyapunov

    n = a_lin.shape[0]
    e = np.zeros((n, n))
    e[:6, 6:] = np.eye(6)
    q = dt * np.eye(n) + 0.5 * dt * dt * e
    phi = np.eye(n) + q @ (a_lin - gain)
    gamma = q @ gain
    out = np.zeros((n, n))
    for j in range(n):
        s = np.zeros((n, n))
        s[j, j] = 1.0
        out[:, j] = np.diag(solve_discrete_lyapunov(phi, gamma @ s @ gamma.T))
    return out


def _fmt(m, indent: int = 0) -> str:
    pad = " " * indent
    rows = [f"{pad}    (" + ", ".join(repr(float(v)) for v in row) + ")," for row in m]
    return "(\n" + "\n".join(rows) + f"\n{pad})"


def _gains(profile: str):
    import numpy as np

    gain, xi, a_lin = design_gains(None, POLES[profile])
    gain = np.where(np.abs(gain) < 1e-9, 0.0, gain)
    xi = np.where(np.abs(xi) < 1e-12, 0.0, xi)
    noise = noise_gains(a_lin, gain)
    noise = np.where(np.abs(noise) < 1e-12, 0.0, noise)
    return gain, xi, noise


def gains_text() -> str:
    """The text of ``detector_gains.py``: per profile the poles, L, Xi and the noise gains."""
    parts = ['"""Observer gains of the fault detector, per detector profile: the poles, the gain L,\n'
             "the Lyapunov matrix Xi of A_o and the residues' noise gains.\n\n"
             "Generated by ``quadfdi design`` (orchestrator/design.py); do not edit by hand.\n"
             '"""\n\nGAINS = {}\n']
    for profile, poles in POLES.items():
        gain, xi, noise = _gains(profile)
        parts.append(f"\nGAINS[{profile!r}] = {{\n"
                     f"    \"poles\": {tuple(pole_list(poles))!r},\n"
                     f"    \"L\": {_fmt(gain, 4)},\n"
                     f"    \"Xi\": {_fmt(xi, 4)},\n"
                     f"    # residue variance per unit measurement variance (noise_gains, at "
                     f"{DESIGN_STEP} s)\n"
                     f"    \"noise_gain\": {_fmt(noise, 4)},\n}}\n")
    parts.append(f"\nDEFAULT = {DEFAULT_PROFILE!r}\n")
    return "".join(parts)


def write_gains_module(path: Path | None = None, ssv_folder: Path | None = None) -> Path:
    """Write every profile's gains into ``detector_gains.py`` (default: the components
    package's), then regenerate the parameter sets in ``ssv_folder`` (default: the project's
    ``ssp/``; ``quadfdi params -w`` in a new process, which imports the new gains); returns the
    module's path."""
    path = path or Path(_detector.__file__).with_name("detector_gains.py")
    path.write_text(gains_text())
    folder = Path(ssv_folder or SYSTEM_DIR)
    subprocess.run([sys.executable, "-m", "quadfdi.orchestrator.cli", "params", "-w", "--dir",
                    str(folder)], check=True, capture_output=True)
    return path


def fault_gains_text() -> str:
    """The text of ``controller_gains.py``: the fault-mode LQR gains of :func:`fault_gains`."""
    gains = fault_gains(spin_up=True)
    parts = ['"""Gains of the controller\'s two-rotor attitude law (``fault_law`` 2), per spin direction\n'
             "of the lost rotor (its yaw reaction sign, ``rigidbody.YAW_SIGN``): rows of (r rad/s,\n"
             "k_1 .. k_6), with the pair's torque command u_b = -(k . (n_a, n_b, w_a, w_b, T_b, T_a))\n"
             "N m, interpolated linearly in the measured yaw rate r. From r = 0 in the direction\n"
             "the body spins up after the loss, up to 3/4 of the steady spin, they are the gains of\n"
             "the finite-horizon LQR along that spin-up (``design.spin_up_gains``); elsewhere those\n"
             "of the LQR at the rate held.\n\n"
             "Generated by ``quadfdi design`` (orchestrator/design.py: ``control.lqr`` with the\n"
             f"weights {FAULT_WEIGHTS!r} on the default airframe); do not edit by hand.\n"
             '"""\n\nGAINS = {}\n']
    for sign, rows in gains.items():
        parts.append(f"\nGAINS[{sign!r}] = {_fmt(rows)}\n")
    parts.append("\n# a rotor isolated with effectiveness left: rows of (r, k_1 .. k_6 of u_b, k_7 .. k_12\n"
                 f"# of u_a), weights {DEGRADED_WEIGHTS!r}\nDEGRADED = {{}}\n")
    for sign, rows in fault_gains(weights=DEGRADED_WEIGHTS, both=True).items():
        parts.append(f"\nDEGRADED[{sign!r}] = {_fmt(rows)}\n")
    return "".join(parts)


def write_fault_gains_module(path: Path | None = None) -> Path:
    """Write the fault-mode gains into ``controller_gains.py`` (default: the components
    package's); returns its path."""
    from ..components import controller as _controller

    path = path or Path(_controller.__file__).with_name("controller_gains.py")
    path.write_text(fault_gains_text())
    return path


def create_command_parser(parser) -> None:
    """``quadfdi design``."""
    parser.set_defaults(command=command)


def command(args) -> int:
    print(write_fault_gains_module())
    print(write_gains_module())
    return 0
