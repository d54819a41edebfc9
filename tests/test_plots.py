"""The quadrotor's plots (:mod:`quadfdi.orchestrator.plots`): the figures built before the data
(:class:`~quadfdi.orchestrator.plots.Layout`, what the helper process does while the run steps)
give the same files, byte for byte, as figures built with their data, whatever time axis the
layout was planned for; and a flag's step is reduced to exactly its change points."""
from __future__ import annotations

import math

import numpy as np
import pytest

from quadfdi.orchestrator import plots as P
from quadfdi.orchestrator.plot_process import HALVES, RecordedColumns


def _changes_loop(t, v):
    """The change points as they were found before numpy: one comparison per sample."""
    tt, vv = [t[0]], [v[0]]
    for k in range(1, len(v)):
        if v[k] != vv[-1]:
            tt.append(t[k])
            vv.append(v[k])
    tt.append(t[-1])
    vv.append(v[-1])
    return tt, vv


@pytest.mark.parametrize("seed", range(12))
def test_changes_are_the_samples_where_a_step_signal_changes(seed):
    rng = np.random.default_rng(seed)
    runs = rng.integers(1, 60, size=rng.integers(1, 40))  # lengths of the constant stretches
    n = int(runs.sum())
    t = [round(k * 0.001, 9) for k in range(n)]
    levels = rng.integers(0, 3, size=len(runs))
    for v in (np.repeat(levels != 0, runs).tolist(),  # Boolean
              np.repeat(levels, runs).tolist(),  # Integer
              np.repeat(np.where(levels == 2, math.nan, levels * 0.5), runs).tolist()):
        tt, vv = P._changes(np.asarray(t), np.asarray(v))
        et, ev = _changes_loop(t, v)
        assert tt.tolist() == et
        np.testing.assert_array_equal(vv, np.asarray(ev))  # NaN matches NaN
    assert P._changes([], []) == ([], [])


class _Source:
    """A recording of every column the plots read: what :class:`RecordedColumns` copies."""

    def __init__(self, n: int):
        rng = np.random.default_rng(1)
        self.times = [round(k * 0.001, 9) for k in range(n)]
        self.names = P.columns_used()
        self.types = ["Boolean" if n.split(".")[1] in ("flag1", "flag2", "fault") else "Real"
                      for n in self.names]
        t = np.asarray(self.times)
        self._arrays = {}
        for name, kind in zip(self.names, self.types):
            if kind == "Boolean":
                self._arrays[name] = (t >= rng.uniform(0.5, 2.5)).astype(float)
            else:
                self._arrays[name] = np.sin(t * rng.uniform(1, 5)) + 0.1 * rng.standard_normal(n)

    def array(self, name):
        return self._arrays.get(name)


@pytest.fixture(scope="module")
def recording():
    """3 s at 1 ms (more samples than a line keeps: the envelopes are drawn) and the job."""
    rec = RecordedColumns(_Source(3000))
    kw = dict(waypoints=[(0.0, 0.0, 0.0, -1.0), (2.0, 1.0, 0.5, -1.0)],
              faults=[(1.0, 3.0, 2, 1.0)], gusts=[(0.5, 1.5)], title="rotor 2 lost at 1 s",
              altitude={"lowest_after_fault": -1.2, "loss_after_fault": 0.3})
    return rec, kw


@pytest.fixture(scope="module")
def drawn_alone(recording, tmp_path_factory):
    rec, kw = recording
    out = tmp_path_factory.mktemp("alone")
    assert [p.name for p in P.write_plots(rec, out, **kw)] == list(P.FIGURES)
    return {name: (out / name).read_bytes() for name in P.FIGURES}


@pytest.mark.parametrize("span", [(0.0, 2.999), (0.0, 30.0), None])  # 30: a run lost early
def test_a_layout_built_beforehand_draws_the_same_bytes(recording, drawn_alone, tmp_path,
                                                        span):
    rec, kw = recording
    layout = P.Layout(kw["title"], span=span)
    layout.warm()
    written = P.write_plots(rec, tmp_path, layout=layout, **kw)
    assert [p.name for p in written] == list(P.FIGURES)
    for name in P.FIGURES:
        assert (tmp_path / name).read_bytes() == drawn_alone[name], name


def test_each_half_draws_its_figures_of_one_layout(recording, drawn_alone, tmp_path):
    rec, kw = recording
    layout = P.Layout(kw["title"], span=(0.0, 3.0))
    layout.warm()
    for half in HALVES:
        written = P.write_plots(rec, tmp_path, only=half, layout=layout, **kw)
        assert sorted(p.name for p in written) == sorted(half)
    for name in P.FIGURES:
        assert (tmp_path / name).read_bytes() == drawn_alone[name], name


def test_a_layout_for_another_title_or_other_figures_is_refused(recording, tmp_path):
    rec, kw = recording
    with pytest.raises(ValueError, match="another title"):
        P.write_plots(rec, tmp_path, layout=P.Layout("another"), **kw)
    with pytest.raises(ValueError, match="other figures"):
        P.write_plots(rec, tmp_path, layout=P.Layout(kw["title"], only=HALVES[0]), **kw)


@pytest.mark.parametrize("opaque", [True, False])
def test_the_png_holds_the_pixels_savefig_writes(tmp_path, opaque):
    """_write_png: the pixels of matplotlib's own PNG (RGB for an opaque figure, RGBA for one
    that is not), its dpi and its Software text."""
    from PIL import Image

    def figure():
        fig = P._canvas(3.0, 2.0)
        ax = fig.subplots()
        ax.plot([0, 1, 2], [0, 1, 0.5], lw=1)
        ax.axvspan(0.5, 1.0, color="gold", alpha=0.2, lw=0)
        ax.set_xlabel("time, s")
        if not opaque:
            fig.patch.set_alpha(0.0)
        return fig

    figure().savefig(tmp_path / "savefig.png", dpi=P._DPI)
    P._write_png(figure(), tmp_path / "ours.png")
    theirs, ours = Image.open(tmp_path / "savefig.png"), Image.open(tmp_path / "ours.png")
    assert ours.mode == ("RGB" if opaque else "RGBA")
    assert ours.info == theirs.info  # dpi and Software
    expected = np.asarray(theirs)
    np.testing.assert_array_equal(np.asarray(ours), expected[:, :, :3] if opaque else expected)


class _Prefix:
    """The first ``n`` rows of a recording, as the helper sees a run still stepping."""

    def __init__(self, rec, n: int):
        self.rec, self.n = rec, n
        self.times, self.names, self.types = rec.times[:n], rec.names, rec.types

    def array(self, name):
        a = self.rec.array(name)
        return None if a is None else a[:self.n]

    def column(self, name):
        return RecordedColumns.column(self, name)


@pytest.mark.parametrize("share", [1.0, 0.5])
def test_figures_drawn_from_their_early_images_are_the_same_bytes(recording, drawn_alone,
                                                                  tmp_path, share):
    """The part under the data drawn from a prefix of the recording, the rest after it: the
    bytes of the figures drawn whole; all five drawn from their early image when the prefix
    is the whole recording (a shorter one may leave some to be drawn whole)."""
    from quadfdi.orchestrator.plots_early import EarlyImages

    rec, kw = recording
    early = EarlyImages(end=rec.times[-1])
    warmed = P.Layout(kw["title"], span=(0.0, rec.times[-1]))
    warmed.warm()
    assert P.write_plots(_Prefix(rec, int(share * len(rec.times))), None, layout=warmed,
                         early=early, **kw) == []
    early.done()
    written = P.write_plots(rec, tmp_path, layout=P.Layout(kw["title"]), early=early, **kw)
    assert [p.name for p in written] == list(P.FIGURES)
    for name in P.FIGURES:
        assert (tmp_path / name).read_bytes() == drawn_alone[name], name
    if share == 1.0:
        assert early.drawn == len(P.FIGURES)


def test_a_figure_whose_shading_changed_is_drawn_whole(recording, tmp_path):
    """A run that stopped before the fault's planned end: the spans differ from the early
    figures', so those with spans are drawn whole, the same bytes as without early images."""
    from quadfdi.orchestrator.plots_early import EarlyImages

    rec, kw = recording
    early = EarlyImages(end=rec.times[-1])
    P.write_plots(rec, None, early=early, **kw)
    early.done()
    stopped = dict(kw, faults=[(1.0, 2.5, 2, 1.0)])
    P.write_plots(rec, tmp_path / "early", early=early, **stopped)
    P.write_plots(rec, tmp_path / "whole", **stopped)
    assert early.drawn == 0  # every figure shades the fault
    for name in P.FIGURES:
        assert (tmp_path / "early" / name).read_bytes() == \
            (tmp_path / "whole" / name).read_bytes(), name
