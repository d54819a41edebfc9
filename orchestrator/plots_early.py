"""The figures of :func:`.plots.write_plots` drawn in two parts: what lies under the data early,
from the recording so far, and the data after the run.

Agg draws an Axes' artists in the order of their ``zorder``: the panel, the shaded fault and gust
spans (1), the axes with their ticks, tick labels and labels (1.5), then the lines (2), the
spines (2.5), texts (3) and the legend (5). Everything under the lines depends on the recording
only through the axes' limits. :class:`EarlyImages` draws it while the run still steps (the
helper process of :mod:`.plot_process` is asked to, once most of the run is recorded, on a
machine with a core to spare for it, :func:`.plot_process.early_worth_it`): the
figures built from the recording so far, every artist from the lines up left out, the canvas
kept. After the run the figure built from the whole recording is drawn from that image and its
own artists from the lines up, in their order, when its axes' limits, labels and shaded spans
are those of the early figure (its :func:`signature`); otherwise, as a run that ended early or
whose last part left the limits, it is drawn whole. Either way the pixels are those of a figure
drawn whole (tests/test_plots.py), and after the run only the lines, the spines, the legends and
the PNG remain to be drawn: about half of a figure's drawing.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["EarlyImages", "signature", "round_limits", "LATE_ZORDER"]

#: artists of this zorder and above (the lines' default) are drawn after the run
LATE_ZORDER = 2.0


#: a panel's data limits are rounded out to multiples of its span's decade / _GRID
_GRID = 5


def round_limits(ax, which: str) -> None:
    """A panel's data limits in ``which`` ("x", "y" or both) widened to the next multiple of a
    fifth of their span's decade (-0.0055..0.0109 -> -0.006..0.012), which matplotlib's
    autoscaling then frames as before: the limits, and so the ticks and everything drawn under
    the data, stay the same while the last part of a run only adds noise to its extremes (a
    30 s flight drawn early at 60 / 75 / 90 % of its steps: with a tenth, 2 / 1 / 0 of the
    five figures had to be drawn whole after the run, with a fifth 1 / 0 / 0). A limit set
    by the figure (the flags' 0/1 axes) stays."""

    box = ax.dataLim
    corners = [[box.x0, box.y0], [box.x1, box.y1]]
    for n, axis in enumerate("xy"):
        lo, hi = corners[0][n], corners[1][n]
        span = hi - lo
        if axis not in which or not (span > 0 and math.isfinite(span)):
            continue
        step = 10.0 ** math.floor(math.log10(span)) / _GRID
        corners[0][n], corners[1][n] = math.floor(lo / step) * step, math.ceil(hi / step) * step
    ax.update_datalim(corners, updatex="x" in which, updatey="y" in which)
    ax.autoscale_view(scalex="x" in which and ax.get_autoscalex_on(),
                      scaley="y" in which and ax.get_autoscaley_on())


def _late(fig) -> list[tuple]:
    """``(axes, its artists from the lines up in drawing order)`` for every panel of ``fig``."""
    out = []
    for ax in fig.axes:
        arts = [a for a in ax.get_children()
                if a.get_zorder() >= LATE_ZORDER and a.get_visible() and not a.get_animated()
                and a is not ax.patch]
        out.append((ax, sorted(arts, key=lambda a: a.get_zorder())))
    return out


def signature(fig, extra=()) -> tuple:
    """What the early image of ``fig`` depends on: every panel's limits (after the aspect of
    an equal-aspect panel is applied), its labels, and ``extra`` (the shaded spans)."""
    out = [tuple(extra)]
    for ax in fig.axes:
        ax.apply_aspect()
        out.append((tuple(ax.viewLim.bounds), ax.get_xlabel(), ax.get_ylabel(),
                    ax.get_position().bounds))
    return tuple(out)


class EarlyImages:
    """The early images of figures by name: :meth:`capture` them from figures of the recording
    so far, then :meth:`draw` the figures of the whole recording from them."""

    def __init__(self, end: float | None = None):
        """``end``: the last time the run is planned to record, s: the time axis of the
        figures drawn early (:func:`.plots.write_plots`)."""
        self.end = end
        self.capturing = True
        #: the figures :meth:`draw` drew from their early image
        self.drawn = 0
        self._images: dict[str, tuple] = {}

    def capture(self, fig, name: str, extra=()) -> None:
        """Draw ``fig`` without its artists from the lines up and keep the canvas."""
        sig = signature(fig, extra)
        late = [a for _, arts in _late(fig) for a in arts]
        for a in late:
            a.set_animated(True)
        try:
            fig.canvas.draw()
            self._images[name] = (sig, np.array(fig.canvas.buffer_rgba()))
        finally:
            for a in late:
                a.set_animated(False)

    def done(self) -> None:
        """The captures are over: the next figures are drawn (:meth:`draw`)."""
        self.capturing = False

    def draw(self, fig, name: str, extra=()) -> bool:
        """Draw ``fig`` from its early image and its artists from the lines up; False (nothing
        drawn) when there is no image of it or the figure's :func:`signature` differs."""
        kept = self._images.pop(name, None)
        if kept is None or kept[0] != signature(fig, extra):
            return False
        pixels = np.asarray(fig.canvas.get_renderer().buffer_rgba())  # at the figure's size
        if pixels.shape != kept[1].shape:
            return False
        pixels[...] = kept[1]
        for ax, arts in _late(fig):
            for a in arts:
                ax.draw_artist(a)
        self.drawn += 1
        return True
