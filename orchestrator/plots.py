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

A 30 s flight at 1 ms (30,000 samples a column) took 0.94 s of CPU for the five figures on the
project's machine: 0.26 s building them (figure, panels, plot calls), 0.47 s of Agg drawing,
0.12 s of PNG. The columns are read as the recorder's float arrays (``array``), never as lists
turned back into arrays (0.15-0.2 s of the building), the PNG is written unfiltered at zlib's
fastest level (:func:`_write_png`), and whatever does not need the recording is a
:class:`Layout` (figures, panels, labels, titles, fixed limits, the time axes' label places),
which the helper process of :mod:`.plot_process` builds and draws once while the run steps:
that drawing makes the tick objects and the text metrics of the labels, which the drawing after
the run reuses. After the run about 0.45 s of CPU remain: 0.05 s adding the data, 0.35 s of Agg
drawing (the lines, 0.1 s of it for the residues' 15 envelopes, and the tick labels' glyphs)
and 0.04 s of PNG; with the part under the data drawn early (:mod:`.plots_early`, on a machine
with a third core), about 0.25 s. For that, the time axis is set from the recording's first and
last time (5 % either side, as matplotlib's autoscaling puts it), and every autoscaled limit is
rounded out (:func:`.plots_early.round_limits`), on every machine: the same run gives the same
figures anywhere.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

from .observers.recorder import Recorder

__all__ = ["write_plots", "write_signal_plots", "Layout", "columns_used", "FIGURES",
           "RESIDUAL_INDEX", "PANELS_PER_FIGURE", "MAX_FIGURES"]

#: the figures of :func:`write_plots`, in the order they are drawn
FIGURES = ("flight_path.png", "fault_flags.png", "residuals.png", "fault_estimates.png",
           "thrust_yaw.png")

#: residual[i] index of each plotted state, the order of eq. (31): phi, theta, psi, x, y, z, ...
RESIDUAL_INDEX = {"phi": 1, "theta": 2, "x": 4, "y": 5, "z": 6}
#: panels of one outputs_<n>.png, and at most this many such figures (the rest: results.csv)
PANELS_PER_FIGURE = 8
MAX_FIGURES = 8
_LOST = 0.99
_DPI = 110
# zlib's fastest level (see _write_png)
_ZLIB_LEVEL = 1
# per line: the panels are about 750 px wide (6.8 in at 110 dpi), so 1000 buckets of a min and
# a max give every pixel column its extremes; more points only cost drawing time, fewer leave
# slits in a dense band (1500: twice the pixels that differ from all samples drawn, for 0.025 s
# of the residues' 0.2 s)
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


def _changes(t: Sequence[float], v: Sequence):
    """A piecewise-constant signal reduced to its change points (exact for a ``post`` step):
    the first sample, every sample that differs from the one before, and the last sample, as
    arrays (on the recorded arrays, 0.02 ms for 30,000 samples; the loop it replaced took
    1.4 ms, and the lists it needed more)."""
    import numpy as np

    if len(v) == 0:
        return t, v
    vv = np.asarray(v)
    keep = np.concatenate(([0], np.flatnonzero(vv[1:] != vv[:-1]) + 1, [len(vv) - 1]))
    return np.asarray(t, dtype=float)[keep], vv[keep]


def _write_png(fig, path: Path, drawn: bool = False) -> None:
    """Draw ``fig`` on its Agg canvas and write it as a PNG file: 8-bit RGB (RGBA if any pixel
    is not opaque), every row unfiltered, zlib's fastest level, with the dpi and the
    ``Software`` text matplotlib's ``savefig`` writes (PNG specification, ISO/IEC 15948).

    The figure's pixels are savefig's; the file is written in 0.04 s of CPU for the five
    figures of a 30 s flight instead of Pillow's 0.08 s at the same zlib level (Pillow tries
    a row filter per row, and the alpha channel of an opaque figure is a quarter of the
    bytes), and is 10-20 % smaller. ``drawn``: the canvas holds the figure already."""
    import struct
    import zlib

    import matplotlib
    import numpy as np

    if not drawn:
        fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())
    opaque = bool((rgba[:, :, 3] == 255).all())
    pixels = rgba[:, :, :3] if opaque else rgba
    height, width, depth = pixels.shape
    rows = np.zeros((height, 1 + width * depth), dtype=np.uint8)  # filter byte 0: none
    rows[:, 1:] = pixels.reshape(height, width * depth)

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data)))

    per_metre = round(fig.dpi / 0.0254)
    software = f"Matplotlib version{matplotlib.__version__}, https://matplotlib.org/"
    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n")
        f.write(chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2 if opaque else 6,
                                           0, 0, 0)))
        f.write(chunk(b"tEXt", b"Software\0" + software.encode("latin-1")))
        f.write(chunk(b"pHYs", struct.pack(">IIB", per_metre, per_metre, 1)))
        f.write(chunk(b"IDAT", zlib.compress(rows.tobytes(), _ZLIB_LEVEL)))
        f.write(chunk(b"IEND", b""))


def _line(ax, t, v, *args, **kw):
    ax.plot(*_envelope(t, v), *args, **kw)


def _canvas(width: float, height: float):
    """A figure of ``width`` x ``height`` in at the PNG's dpi on its own Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=_DPI)
    FigureCanvasAgg(fig)
    return fig


def _figure(rows: int, height: float = 2.2, width: float = 8.0):
    """A figure of ``rows`` panels over one time axis, on fixed margins (in inches: room for
    the y tick labels and a two-line label on the left, the x label below, a title above).
    Constrained layout measured every text of the figure and took half of the plotting time."""
    total = 0.8 + height * rows
    fig = _canvas(width, total)
    left, right, bottom, top, gap = 1.0, 0.2, 0.5, 0.35, 0.12  # in
    fig.subplots_adjust(left=left / width, right=1.0 - right / width, bottom=bottom / total,
                        top=1.0 - top / total,
                        hspace=gap * rows / max(total - bottom - top - gap * (rows - 1), 0.1))
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    axes[-1].set_xlabel("time, s")
    return fig, list(axes)


def _flight_layout():
    fig = _canvas(10, 4.5)
    # fixed margins, in inches of the 10 x 4.5 in figure (see _figure)
    fig.subplots_adjust(left=0.8 / 10, right=1.0 - 0.2 / 10, bottom=0.55 / 4.5,
                        top=1.0 - 0.6 / 4.5, wspace=0.25)
    top, alt = fig.subplots(1, 2, width_ratios=(1, 1.4))
    top.set_xlabel("y (east), m")
    top.set_ylabel("x (north), m")
    top.set_aspect("equal", adjustable="datalim")
    # y = 1: where matplotlib would place them (nothing is drawn above the panels), without its
    # measuring the panels' decorations at every drawing (a sixth of drawing this figure)
    top.set_title("top view", fontsize=9, y=1.0)
    alt.set_xlabel("time, s")
    alt.set_ylabel("altitude -z, m")
    alt.set_title("altitude", fontsize=9, y=1.0)
    return fig, [top, alt], [alt]


def _flags_layout():
    fig, axes = _figure(3, 1.4)
    for ax, n in zip(axes, _FLAGS):
        ax.set_ylabel(n)
        ax.set_ylim(-0.15, 1.15)
        ax.set_yticks([0, 1])
    return fig, axes, axes


def _panels_layout(height: float, ylabels: Sequence[str | None]):
    fig, axes = _figure(len(ylabels), height)
    for ax, label in zip(axes, ylabels):
        if label is not None:  # None: it depends on the data
            ax.set_ylabel(label)
    return fig, axes, axes


_FLAGS = ("flag1", "flag2", "fault")
_LAYOUTS = {"flight_path.png": _flight_layout, "fault_flags.png": _flags_layout,
            "residuals.png": lambda: _panels_layout(1.5, list(RESIDUAL_INDEX)),
            "fault_estimates.png": lambda: _panels_layout(2.0, ("alpha_hat", "alpha_hat_ma")),
            "thrust_yaw.png": lambda: _panels_layout(2.0, ("thrust, N", None))}


class Layout:
    """The figures of :func:`write_plots` before their data: figure, canvas, panels, axis
    labels, titles and fixed limits (the flags' 0/1 axes), for the figures ``only`` (default
    all). Nothing here reads the recording, so a helper process builds it while the run steps
    (:mod:`.plot_process`) and after the run only the data remain to be drawn.

    ``span``: the time axis ``(start, end)`` the run is planned for, the x limits of the time
    panels until the data come (:meth:`warm` draws them on it); the data put the time axes
    back to matplotlib's autoscaling, so the figures do not depend on it (a run that stops
    early gets the axis of its data). The figures are drawn once, by :func:`write_plots`."""

    def __init__(self, title: str = "", only: Sequence[str] | None = None,
                 span: tuple[float, float] | None = None):
        self.title = title
        #: name -> (figure, its panels, the panels over time)
        self.figures: dict[str, tuple] = {}
        want = set(FIGURES if only is None else only)
        for name, build in _LAYOUTS.items():
            if name not in want:
                continue
            fig, axes, timed = build()
            if title:
                fig.suptitle(title, fontsize=10)
            if span is not None:
                margin = 0.05 * (span[1] - span[0])  # the autoscaling's axes.xmargin
                timed[0].set_xlim(span[0] - margin, span[1] + margin)  # shared by the panels
            self.figures[name] = (fig, axes, timed)

    def warm(self) -> None:
        """Draw every figure once without its data: the tick objects, the text metrics of
        the labels and titles and the canvas' renderer are made now, not after the run.

        The time axes' labels then keep the place this drawing gave them: matplotlib places
        an x label below the tick labels of the axis and of every axis sharing it, measured at
        every drawing (8 % of drawing the five figures), and the time axis' tick labels are
        one line of digits, as high whatever the data."""
        for fig, _, timed in self.figures.values():
            fig.canvas.draw()
            for ax in timed:
                label = ax.xaxis.label
                ax.xaxis.set_label_coords(*label.get_position(), transform=label.get_transform())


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
                only: Sequence[str] | None = None, layout: Layout | None = None,
                early=None) -> list[Path]:
    """Write the plots into folder ``out``; returns the files written.

    ``only``: the names of :data:`FIGURES` to draw (default all).
    ``altitude``: the summary's altitude figures; the lowest point after the fault and the
    altitude lost after it are marked on the altitude plot.
    ``waypoints`` are ``(t, x, y, z)`` (:func:`quadfdi.components.trajectory.waypoints`),
    ``faults`` ``(t_start, t_end, rotor, alpha)`` (:func:`.observers.fault_intervals`), ``gusts``
    ``(t_start, t_end)`` (:func:`.observers.gust_intervals`).
    ``layout``: the figures built beforehand, with this ``title``, for at least ``only``
    (default: built here); the same bytes either way.
    ``early``: a :class:`.plots_early.EarlyImages`; while it captures, the figures are drawn
    into it from this (partial) recording and no file is written (``out`` may be None);
    afterwards each figure is drawn from its early image where it still fits. The same bytes.
    """
    import numpy as np

    want = [n for n in FIGURES if only is None or n in only]
    layout = Layout(title, want) if layout is None else layout
    if layout.title != title or not set(want) <= set(layout.figures):
        raise ValueError("write_plots: the layout was built for another title or other figures")
    from .plots_early import round_limits

    capturing = early is not None and early.capturing
    if not capturing:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
    t = np.asarray(rec.times, dtype=float)
    written: list[Path] = []
    spans = (tuple(map(tuple, faults)), tuple(map(tuple, gusts)))  # shaded under the data

    def real(name: str):  # a Real column as float64 (the recorder's own array)
        a = rec.array(name)
        return None if a is None else np.asarray(a, dtype=float)

    def figure(name: str):
        fig, axes, timed = layout.figures[name]
        for ax in timed:  # the data's own time axis (see Layout)
            ax.set_autoscalex_on(True)
        return fig, axes

    def save(fig, name: str) -> None:
        timed = layout.figures[name][2]
        if timed and len(t):
            # the time axis: the recording's (or, drawn early, the one planned), 5 % either side
            # as matplotlib's autoscaling puts it, set so that both give the same limits
            end = early.end if capturing and early.end is not None else float(t[-1])
            margin = 0.05 * (end - float(t[0]))
            if margin > 0:
                timed[0].set_xlim(float(t[0]) - margin, end + margin)
        for ax in fig.axes:  # the top view in both directions, a time panel in y
            round_limits(ax, "y" if ax in timed else "xy")
        if capturing:
            early.capture(fig, name, spans)
            return
        path = out / name
        _write_png(fig, path, drawn=early is not None and early.draw(fig, name, spans))
        written.append(path)

    # flight path
    pos = [real(f"{plant}.pos[{i}]") for i in (1, 2, 3)]
    ref = [real(f"{trajectory}.pos_ref[{i}]") for i in (1, 2, 3)]
    has_pos, has_ref = all(p is not None for p in pos), all(r is not None for r in ref)
    if "flight_path.png" in want and (has_pos or has_ref):
        fig, (top, alt) = figure("flight_path.png")
        every = max(1, len(t) // _MAX_POINTS)
        if has_ref:
            top.plot(ref[1][::every], ref[0][::every], "--", color="0.5", lw=1,
                     label="reference")
            _line(alt, t, -ref[2], "--", color="0.5", lw=1, label="reference")
        if has_pos:
            top.plot(pos[1][::every], pos[0][::every], color="C0", lw=1.2, label="flight")
            _line(alt, t, -pos[2], color="C0", lw=1.2, label="flight")
        if waypoints:
            top.plot([w[2] for w in waypoints], [w[1] for w in waypoints], "o", color="green",
                     ms=5, label="waypoints")
            for n, w in enumerate(waypoints, start=1):
                top.annotate(str(n), (w[2], w[1]), textcoords="offset points", xytext=(4, 4),
                             fontsize=8, color="green")
        top.legend(fontsize=8)
        low = (altitude or {}).get("lowest_after_fault")
        if low is not None and has_pos and faults:
            # the first of the lowest samples from the fault on, where the summary's lowest
            # altitude is marked
            gap = np.where(t >= faults[0][0] - 1e-9, -pos[2] - low, np.inf)
            k = int(np.argmin(np.where(np.isnan(gap), np.inf, gap)))
            alt.plot([t[k]], [low], "v", color="C3", ms=7,
                     label=f"lowest after the fault {low:.2f} m "
                           f"(lost {altitude.get('loss_after_fault') or 0.0:.2f} m)")
        _shade(alt, faults, gusts)
        alt.legend(fontsize=8)
        save(fig, "flight_path.png")

    # fault flags (Fig. 10)
    flags = [(n, rec.column(f"{detector}.{n}")) for n in _FLAGS]
    if "fault_flags.png" in want and any(v is not None for _, v in flags):
        fig, axes = figure("fault_flags.png")
        for ax, (n, v) in zip(axes, flags):
            _shade(ax, faults, gusts)
            if v is None:
                _missing(ax, f"{detector}.{n}")
            else:
                ax.step(*_changes(t, v), where="post", color="C0", lw=1.2)
        save(fig, "fault_flags.png")

    # residues and bounds (Fig. 6)
    res = {k: (real(f"{detector}.residual[{i}]"), real(f"{detector}.bound_upper[{i}]"),
               real(f"{detector}.bound_lower[{i}]")) for k, i in RESIDUAL_INDEX.items()}
    if "residuals.png" in want and any(r[0] is not None for r in res.values()):
        fig, axes = figure("residuals.png")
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
        axes[0].legend(fontsize=7, ncol=3, loc="upper right")
        save(fig, "residuals.png")

    # fault estimates (Figs. 8-9)
    est = [[real(f"{detector}.{b}[{i}]") for i in range(1, 5)]
           for b in ("alpha_hat", "alpha_hat_ma")]
    if "fault_estimates.png" in want and any(v is not None for e in est for v in e):
        fig, axes = figure("fault_estimates.png")
        for ax, b, e in zip(axes, ("alpha_hat", "alpha_hat_ma"), est):
            _shade(ax, faults, gusts)
            if all(v is None for v in e):
                _missing(ax, f"{detector}.{b}")
            for i, v in enumerate(e, start=1):
                if v is not None:
                    _line(ax, t, v, lw=1, label=f"rotor {i}")
        axes[0].legend(fontsize=7, ncol=4, loc="upper left")
        save(fig, "fault_estimates.png")

    # rotor thrusts and yaw rate
    thrust = [real(f"{plant}.thrust[{i}]") for i in range(1, 5)]
    yaw = real(f"{plant}.omega[3]")
    yaw_name = "body rate r"
    if yaw is None:
        yaw, yaw_name = real(f"{plant}.eta_dot[3]"), "psi_dot"
    if "thrust_yaw.png" in want and (any(v is not None for v in thrust) or yaw is not None):
        fig, axes = figure("thrust_yaw.png")
        _shade(axes[0], faults, gusts)
        _shade(axes[1], faults, gusts)
        if all(v is None for v in thrust):
            _missing(axes[0], f"{plant}.thrust")
        for i, v in enumerate(thrust, start=1):
            if v is not None:
                _line(axes[0], t, v, lw=1, label=f"rotor {i}")
        axes[0].legend(fontsize=7, ncol=4, loc="upper left")
        if yaw is None:
            _missing(axes[1], "yaw rate")
        else:
            _line(axes[1], t, yaw, color="C4", lw=1)
        axes[1].set_ylabel(f"yaw rate ({yaw_name}), rad/s")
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
        if title:
            fig.suptitle(title, fontsize=10)
        path = out / f"outputs_{page // PANELS_PER_FIGURE + 1}.png"
        _write_png(fig, path)
        written.append(path)
    return written
