"""Design-time computation of the detector's observer gain L and Lyapunov matrix Xi.

Run ``quadfdi design`` after changing the airframe or the poles: it linearizes the observer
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

import subprocess
import sys
import warnings
from pathlib import Path

from ..components import detector as _detector
from ..components.rigidbody import body_constants
from .paths import SYSTEM_DIR

__all__ = ["POLES", "DEFAULT_PROFILE", "DESIGN_STEP", "ROTATION", "TRANSLATION", "pole_list",
           "linearize_hover", "design_gains", "noise_gains", "gains_text", "write_gains_module",
           "create_command_parser"]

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


def create_command_parser(parser) -> None:
    """``quadfdi design``."""
    parser.set_defaults(command=command)


def command(args) -> int:
    print(write_gains_module())
    return 0
