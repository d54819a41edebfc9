"""PNG plots of a recorded run, in the manner of the paper's figures.

* ``flight_path.png``: top view (x-y) with the waypoints, and altitude -z over time with the
  lowest point after the fault (Figs. 11-12);
* ``fault_flags.png``: detector flag1, flag2 and fault over time with the fault intervals shaded
  (red: alpha >= 0.99, a lost rotor; yellow: a loss of effectiveness) and the gust green (Fig. 10);
* ``residuals.png``: residues of phi, theta, x, y, z with their adaptive bounds (Fig. 6);
* ``fault_estimates.png``: alpha_hat and its moving average alpha_hat_ma (Figs. 8-9);
* ``thrust_yaw.png``: rotor thrusts and yaw rate.

A figure whose variables were not recorded is skipped, a panel whose variable is missing says
so: a run without the detector still gets its flight path. Any other system gets
:func:`write_signal_plots`: ``outputs_<n>.png``, one panel per recorded output (a line for a
Real, steps for an Integer, Boolean or Enumeration, steps over the distinct values for a String),
:data:`PANELS_PER_FIGURE` panels a figure. Uses matplotlib's Agg canvas directly (no pyplot, no
global backend change).
"""
from __future__ import annotations

import math

from pathlib import Path
from typing import Sequence

from .observers.recorder import Recorder

__all__ = ["write_plots", "write_signal_plots", "columns_used", "FIGURES", "RESIDUAL_INDEX",
           "PANELS_PER_FIGURE", "MAX_FIGURES"]

#: the figures of :func:`write_plots`, in the order they are drawn
FIGURES = ("flight_path.png", "fault_flags.png", "residuals.png", "fault_estimates.png",
           "thrust_yaw.png")

#: residual[i] index of each plotted state, the order of eq. (31): phi, theta, psi, x, y, z, ...
RESIDUAL_INDEX = {"phi": 1, "theta": 2, "x": 4, "y": 5, "z": 6}
#: panels of one outputs_<n>.png, and at most this many such figures (the rest: results.csv)
PANELS_PER_FIGURE = 8
MAX_FIGURES = 8
_LOST = 0.99
# per line: the panels are about 750 px wide (6.8 in at 110 dpi), so 1000 buckets of a min and
# a max give every pixel column its extremes; more points only cost drawing time
_MAX_POINTS = 2000


def columns_used(plant: str = "plant", trajectory: str = "trajectory",
                 detector: str = "detector") -> list[str]:
    """Every ``component.output`` :func:`write_plots` reads (what a helper process is sent)."""
    names = [f"{plant}.pos[{i}]" for i in (1, 2, 3)] + [f"{trajectory}.pos_ref[{i}]"
                                                        for i in (1, 2, 3)]
    names += [f"{detector}.{n}" for n in ("flag1", "flag2", "fault")]
    for i in RESIDUAL_INDEX.values():
        names += [f"{detector}.{b}[{i}]" for b in ("residual", "bound_upper", "bound_lower")]
    names += [f"{detector}.{b}[{i}]" for b in ("alpha_hat", "alpha_hat_ma") for i in range(1, 5)]
    names += [f"{plant}.thrust[{i}]" for i in range(1, 5)]
    return names + [f"{plant}.omega[3]", f"{plant}.eta_dot[3]"]


def _envelope(t: Sequence[float], v: Sequence[float]):
    """``(t, v)`` thinned to about _MAX_POINTS by keeping each bucket's min and max in time
    order, so short spikes (a residue crossing its bound) stay visible."""
    import numpy as np

    n = len(t)
    if n <= _MAX_POINTS:
        return t, v
    b = -(-n // (_MAX_POINTS // 2))
    m = n // b * b
    tt = np.asarray(t[:m], dtype=float).reshape(-1, b)
    vv = np.asarray(v[:m], dtype=float).reshape(-1, b)
    i, j = vv.argmin(axis=1), vv.argmax(axis=1)
    first, second = np.minimum(i, j), np.maximum(i, j)
    rows = np.arange(len(vv))
    t_out = np.column_stack([tt[rows, first], tt[rows, second]]).ravel()
    v_out = np.column_stack([vv[rows, first], vv[rows, second]]).ravel()
    return (np.concatenate([t_out, np.asarray(t[m:], dtype=float)]),
            np.concatenate([v_out, np.asarray(v[m:], dtype=float)]))


def _changes(t: Sequence[float], v: Sequence[float]):
    """A piecewise-constant signal reduced to its change points (exact for a ``post`` step)."""
    if not v:
        return t, v
    tt, vv = [t[0]], [v[0]]
    for k in range(1, len(v)):
        if v[k] != vv[-1]:
            tt.append(t[k])
            vv.append(v[k])
    tt.append(t[-1])
    vv.append(v[-1])
    return tt, vv


def _line(ax, t, v, *args, **kw):
    ax.plot(*_envelope(t, v), *args, **kw)


def _figure(rows: int, height: float = 2.2, width: float = 8.0):
    """A figure of ``rows`` panels over one time axis, on fixed margins (in inches: room for
    the y tick labels and a two-line label on the left, the x label below, a title above).
    Constrained layout measured every text of the figure and took half of the plotting time."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    total = 0.8 + height * rows
    fig = Figure(figsize=(width, total))
    FigureCanvasAgg(fig)
    left, right, bottom, top, gap = 1.0, 0.2, 0.5, 0.35, 0.12  # in
    fig.subplots_adjust(left=left / width, right=1.0 - right / width, bottom=bottom / total,
                        top=1.0 - top / total,
                        hspace=gap * rows / max(total - bottom - top - gap * (rows - 1), 0.1))
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    return fig, list(axes)


def _shade(ax, faults: Sequence[tuple], gusts: Sequence[tuple]) -> None:
    for t0, t1, rotor, a in faults:
        ax.axvspan(t0, t1, color="red" if a >= _LOST else "gold", alpha=0.2, lw=0)
    for t0, t1 in gusts:
        ax.axvspan(t0, t1, color="green", alpha=0.2, lw=0)


def _missing(ax, name: str) -> None:
    ax.text(0.5, 0.5, f"{name} not recorded", ha="center", va="center", transform=ax.transAxes,
            color="0.4")


def write_plots(rec: Recorder, out: str | Path, *,
                waypoints: Sequence[tuple[float, float, float, float]] | None = None,
                faults: Sequence[tuple[float, float, int, float]] = (),
                gusts: Sequence[tuple[float, float]] = (), title: str = "",
                plant: str = "plant", trajectory: str = "trajectory",
                detector: str = "detector", altitude: dict | None = None,
                only: Sequence[str] | None = None) -> list[Path]:
    """Write the plots into folder ``out``; returns the files written.

    ``only``: the names of :data:`FIGURES` to draw (default all).
    ``altitude``: the summary's altitude figures; the lowest point after the fault and the
    altitude lost after it are marked on the altitude plot.
    ``waypoints`` are ``(t, x, y, z)`` (:func:`quadfdi.components.trajectory.waypoints`),
    ``faults`` ``(t_start, t_end, rotor, alpha)`` (:func:`.observers.fault_intervals`), ``gusts``
    ``(t_start, t_end)`` (:func:`.observers.gust_intervals`).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t = rec.times
    col = rec.column
    written: list[Path] = []
    want = set(FIGURES if only is None else only)

    def save(fig, name: str) -> None:
        if title:
            fig.suptitle(title, fontsize=10)
        path = out / name
        fig.savefig(path, dpi=110)
        written.append(path)

    # flight path
    pos = [col(f"{plant}.pos[{i}]") for i in (1, 2, 3)]
    ref = [col(f"{trajectory}.pos_ref[{i}]") for i in (1, 2, 3)]
    if "flight_path.png" in want and (all(p is not None for p in pos)
                                      or all(r is not None for r in ref)):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(figsize=(10, 4.5))
        FigureCanvasAgg(fig)
        # fixed margins, in inches of the 10 x 4.5 in figure (see _figure)
        fig.subplots_adjust(left=0.8 / 10, right=1.0 - 0.2 / 10, bottom=0.55 / 4.5,
                            top=1.0 - 0.6 / 4.5, wspace=0.25)
        top, alt = fig.subplots(1, 2, width_ratios=(1, 1.4))
        if all(r is not None for r in ref):
            every = max(1, len(t) // _MAX_POINTS)
            top.plot(ref[1][::every], ref[0][::every], "--", color="0.5", lw=1,
                     label="reference")
            _line(alt, t, [-z for z in ref[2]], "--", color="0.5", lw=1, label="reference")
        if all(p is not None for p in pos):
            every = max(1, len(t) // _MAX_POINTS)
            top.plot(pos[1][::every], pos[0][::every], color="C0", lw=1.2, label="flight")
            _line(alt, t, [-z for z in pos[2]], color="C0", lw=1.2, label="flight")
        if waypoints:
            top.plot([w[2] for w in waypoints], [w[1] for w in waypoints], "o", color="green",
                     ms=5, label="waypoints")
            for n, w in enumerate(waypoints, start=1):
                top.annotate(str(n), (w[2], w[1]), textcoords="offset points", xytext=(4, 4),
                             fontsize=8, color="green")
        top.set_xlabel("y (east), m")
        top.set_ylabel("x (north), m")
        top.set_aspect("equal", adjustable="datalim")
        top.legend(fontsize=8)
        top.set_title("top view", fontsize=9)
        low = (altitude or {}).get("lowest_after_fault")
        if low is not None and all(p is not None for p in pos):
            k = min(range(len(t)), key=lambda i: (-pos[2][i] - low, i)
                    if t[i] >= faults[0][0] - 1e-9 else (math.inf, i)) if faults else None
            if k is not None:
                alt.plot([t[k]], [low], "v", color="C3", ms=7,
                         label=f"lowest after the fault {low:.2f} m "
                               f"(lost {altitude.get('loss_after_fault') or 0.0:.2f} m)")
        alt.set_xlabel("time, s")
        alt.set_ylabel("altitude -z, m")
        _shade(alt, faults, gusts)
        alt.legend(fontsize=8)
        alt.set_title("altitude", fontsize=9)
        save(fig, "flight_path.png")

    # fault flags (Fig. 10)
    flags = [(n, col(f"{detector}.{n}")) for n in ("flag1", "flag2", "fault")]
    if "fault_flags.png" in want and any(v is not None for _, v in flags):
        fig, axes = _figure(3, 1.4)
        for ax, (n, v) in zip(axes, flags):
            _shade(ax, faults, gusts)
            if v is None:
                _missing(ax, f"{detector}.{n}")
            else:
                ax.step(*_changes(t, v), where="post", color="C0", lw=1.2)
            ax.set_ylabel(n)
            ax.set_ylim(-0.15, 1.15)
            ax.set_yticks([0, 1])
        axes[-1].set_xlabel("time, s")
        save(fig, "fault_flags.png")

    # residues and bounds (Fig. 6)
    res = {k: (col(f"{detector}.residual[{i}]"), col(f"{detector}.bound_upper[{i}]"),
               col(f"{detector}.bound_lower[{i}]")) for k, i in RESIDUAL_INDEX.items()}
    if "residuals.png" in want and any(r[0] is not None for r in res.values()):
        fig, axes = _figure(len(res), 1.5)
        for ax, (k, (r, up, lo)) in zip(axes, res.items()):
            _shade(ax, faults, gusts)
            if r is None:
                _missing(ax, f"residual of {k}")
            else:
                _line(ax, t, r, color="C3", lw=1, label="residue")
                if up is not None:
                    _line(ax, t, up, color="C0", lw=0.8, label="upper bound")
                if lo is not None:
                    _line(ax, t, lo, color="k", lw=0.8, label="lower bound")
            ax.set_ylabel(k)
        axes[0].legend(fontsize=7, ncol=3, loc="upper right")
        axes[-1].set_xlabel("time, s")
        save(fig, "residuals.png")

    # fault estimates (Figs. 8-9)
    est = [[col(f"{detector}.{b}[{i}]") for i in range(1, 5)] for b in ("alpha_hat", "alpha_hat_ma")]
    if "fault_estimates.png" in want and any(v is not None for e in est for v in e):
        fig, axes = _figure(2, 2.0)
        for ax, b, e in zip(axes, ("alpha_hat", "alpha_hat_ma"), est):
            _shade(ax, faults, gusts)
            if all(v is None for v in e):
                _missing(ax, f"{detector}.{b}")
            for i, v in enumerate(e, start=1):
                if v is not None:
                    _line(ax, t, v, lw=1, label=f"rotor {i}")
            ax.set_ylabel(b)
        axes[0].legend(fontsize=7, ncol=4, loc="upper left")
        axes[-1].set_xlabel("time, s")
        save(fig, "fault_estimates.png")

    # rotor thrusts and yaw rate
    thrust = [col(f"{plant}.thrust[{i}]") for i in range(1, 5)]
    yaw = col(f"{plant}.omega[3]")
    yaw_name = "body rate r"
    if yaw is None:
        yaw, yaw_name = col(f"{plant}.eta_dot[3]"), "psi_dot"
    if "thrust_yaw.png" in want and (any(v is not None for v in thrust) or yaw is not None):
        fig, axes = _figure(2, 2.0)
        _shade(axes[0], faults, gusts)
        _shade(axes[1], faults, gusts)
        if all(v is None for v in thrust):
            _missing(axes[0], f"{plant}.thrust")
        for i, v in enumerate(thrust, start=1):
            if v is not None:
                _line(axes[0], t, v, lw=1, label=f"rotor {i}")
        axes[0].set_ylabel("thrust, N")
        axes[0].legend(fontsize=7, ncol=4, loc="upper left")
        if yaw is None:
            _missing(axes[1], "yaw rate")
        else:
            _line(axes[1], t, yaw, color="C4", lw=1)
        axes[1].set_ylabel(f"yaw rate ({yaw_name}), rad/s")
        axes[1].set_xlabel("time, s")
        save(fig, "thrust_yaw.png")
    return written


def write_signal_plots(rec: Recorder, out: str | Path, *, title: str = "") -> list[Path]:
    """Write ``outputs_1.png``, ``outputs_2.png``, ... into folder ``out``: one panel per
    recorded output over time, :data:`PANELS_PER_FIGURE` a figure, at most
    :data:`MAX_FIGURES` figures; returns the files written."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t = rec.times
    names = rec.names[:PANELS_PER_FIGURE * MAX_FIGURES]
    written: list[Path] = []
    for page in range(0, len(names), PANELS_PER_FIGURE):
        chunk = names[page:page + PANELS_PER_FIGURE]
        fig, axes = _figure(len(chunk), 1.5)
        for ax, name in zip(axes, chunk):
            kind = rec.types[rec.names.index(name)]
            v = rec.column(name)
            if kind == "Real":
                _line(ax, t, v, color="C0", lw=1)
            elif kind == "String":
                levels = list(dict.fromkeys(v))
                ax.step(*_changes(t, [levels.index(x) for x in v]), where="post", color="C2",
                        lw=1.2)
                ax.set_yticks(range(len(levels)))
                ax.set_yticklabels([x if len(x) <= 12 else x[:11] + "~" for x in levels],
                                   fontsize=7)
            else:
                ax.step(*_changes(t, [int(x) for x in v]), where="post", color="C1", lw=1.2)
            ax.set_ylabel(f"{name}\n({kind})", fontsize=8)
        axes[-1].set_xlabel("time, s")
        if title:
            fig.suptitle(title, fontsize=10)
        path = out / f"outputs_{page // PANELS_PER_FIGURE + 1}.png"
        fig.savefig(path, dpi=110)
        written.append(path)
    return written
