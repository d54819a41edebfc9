"""The report of a campaign: fault-detection statistics as plots and a short text summary.

:func:`write_report` reads the rows of ``results.csv`` (as :func:`.campaign.run_campaign` makes
them) and writes into the campaign folder (matplotlib, Agg backend):

* ``detection_delay.png``: the detection delay's distribution per severity (loss of
  effectiveness), detected faults only;
* ``detection_rate.png``: the share of faults detected (a rotor isolated) against the loss of
  effectiveness, overall and per rotor;
* ``false_alarms.png``: the false-alarm time of each flight (alarm time before the fault onset,
  or in the whole of a fault-free flight), flights with and without a gust apart;
* ``tracking_after_fault.png``: the largest tracking error from the fault onset on against the
  fault time, coloured by severity, crashes marked;
* ``threshold_tradeoff.png`` when the spec varies a detector parameter: detection rate against
  false-alarm rate (share of flights with any false alarm) and against the share of flights
  lost before any fault (a false isolation switches the controller to its fault mode), one
  point per value;
* ``factor_<name>.png`` for every other component parameter the spec varies (sensor noise scale,
  latency, mass, ...): false-alarm and detection rates with their 95 % intervals and the
  detection delay against it, one line per block (:mod:`.study`);

and ``summary.txt``, the text :func:`format_summary` returns. A plot without data is skipped.

Faulty flight: fault.rotor > 0, fault.loe > 0, and the flight lasted to the fault time (one
lost before it counts as lost without a fault). Statistics leave out the cases
whose run failed (a software error) and those pending (not finished yet by the infrastructure),
and count them apart; a crash (vehicle lost) is an outcome and stays in.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, Sequence

from ..text import fmt
from .study import faulty, format_study, plot_study, quantile as _q, study, varied_factors

__all__ = ["write_report", "format_summary", "severity_groups", "tradeoff", "faulty",
           "REPORT_FILES", "REPORT_GLOBS"]

#: every file :func:`write_report` may write into the campaign folder
REPORT_FILES = ("detection_delay.png", "detection_rate.png", "false_alarms.png",
                "tracking_after_fault.png", "threshold_tradeoff.png", "summary.txt")
#: and the files named after the factors it studies
REPORT_GLOBS = ("factor_*.png",)


def _has_gust(row: dict) -> bool:
    return bool(row.get("gust.duration")) and bool(row.get("gust.force") or row.get("gust.moment"))


def _ran(rows: Iterable[dict]) -> list[dict]:
    return [r for r in rows if r.get("status") in ("completed", "crashed")]


def severity_groups(rows: Sequence[dict]) -> list[tuple[str, float, list[dict]]]:
    """(label, centre, rows) per severity: each distinct LOE when there are at most 12, else
    10 % bins."""
    rows = [r for r in rows if faulty(r)]
    values = sorted({round(r["fault.loe"], 6) for r in rows})
    if len(values) <= 12:
        return [(f"{v * 100:g} %", v, [r for r in rows if round(r["fault.loe"], 6) == v])
                for v in values]
    out = []
    for k in range(10):
        lo, hi = k / 10, (k + 1) / 10
        grp = [r for r in rows if lo < r["fault.loe"] <= hi or (k == 0 and r["fault.loe"] == 0)]
        if grp:
            out.append((f"{lo * 100:g}-{hi * 100:g} %", (lo + hi) / 2, grp))
    return out


def _rate(rows: Sequence[dict], key: str = "detected") -> float | None:
    vals = [r.get(key) for r in rows if r.get(key) is not None]
    return sum(vals) / len(vals) if vals else None


def _false_alarm_flights(rows: Sequence[dict]) -> list[dict]:
    return [r for r in rows if r.get("false_alarm_time") is not None]


def _lost_before_fault(row: dict) -> bool:
    """The vehicle was lost in a fault-free flight, or before its fault's onset."""
    return row.get("status") == "crashed" and not faulty(row)


def tradeoff(rows: Sequence[dict], factor: str
             ) -> list[tuple[Any, float | None, float | None, float | None, int]]:
    """(value, detection rate over faulty flights, false-alarm rate over all flights, share of
    flights lost before any fault, flights) for each value of ``factor``, sorted by value."""
    rows = _ran(rows)
    out = []
    for v in sorted({r[factor] for r in rows if r.get(factor) is not None}):
        grp = [r for r in rows if r.get(factor) == v]
        fa = _false_alarm_flights(grp)
        fa_rate = (sum(r["false_alarm_time"] > 0 for r in fa) / len(fa)) if fa else None
        lost = sum(_lost_before_fault(r) for r in grp) / len(grp)
        out.append((v, _rate([r for r in grp if faulty(r)]), fa_rate, lost, len(grp)))
    return out


def _threshold_factors(rows: Sequence[dict]) -> list[str]:
    return varied_factors(rows, prefix="detector.")


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.0f} %"


def format_summary(rows: Sequence[dict], title: str = "", out: Path | None = None,
                   ran: int | None = None, skipped: int | None = None,
                   wall_time: float | None = None) -> str:
    """A few lines: statuses, detection, delays and tracking per severity, false alarms, and the
    threshold trade-off."""
    lines = []
    status = {}
    for r in rows:
        status[r.get("status")] = status.get(r.get("status"), 0) + 1
    head = f"campaign {title}: {len(rows)} cases" if title else f"campaign: {len(rows)} cases"
    head += " (" + ", ".join(f"{n} {s}" for s, n in sorted(status.items(), key=str)) + ")"
    if ran is not None:
        head += f"; ran {ran}, {skipped} from an earlier run"
    if wall_time is not None:
        head += f"; {wall_time:.1f} s"
    lines.append(head)
    if out is not None:
        lines.append(f"folder: {out}")
    failed = [r for r in rows if r.get("status") not in ("completed", "crashed", "pending")]
    for r in failed[:3]:
        lines.append(f"  failed {r['case']}: {r.get('error')}")
    if len(failed) > 3:
        lines.append(f"  ... and {len(failed) - 3} more failed (see results.csv)")
    pending = [r for r in rows if r.get("status") == "pending"]
    if pending:
        lines.append(f"pending {len(pending)} (not finished by the infrastructure; run the same "
                     "command again to run them):")
        why: dict[str, list[str]] = {}
        for r in pending:
            why.setdefault(str(r.get("error")), []).append(r["case"])
        for text, ids in list(why.items())[:3]:
            more = f", ... ({len(ids)} cases)" if len(ids) > 3 else ""
            lines.append(f"  {', '.join(ids[:3])}{more}: {text}")
        if len(why) > 3:
            lines.append(f"  ... and {len(why) - 3} more reasons (see results.csv)")
    good = _ran(rows)
    fl = [r for r in good if faulty(r)]
    if fl:
        det = [r for r in fl if r.get("detected")]
        iso = [r for r in det if r.get("isolation_correct")]
        delays = [r["detection_delay"] * 1e3 for r in det]
        lines.append(f"faulty flights {len(fl)}: detected {len(det)} "
                     f"({_pct(len(det) / len(fl))}), right rotor {len(iso)}; delay ms median "
                     f"{fmt(_q(delays, .5), '.0f')}, 90 % {fmt(_q(delays, .9), '.0f')}, max "
                     f"{fmt(_q(delays, 1.0), '.0f')}; crashed "
                     f"{sum(r['status'] == 'crashed' for r in fl)}")
        lines.append(f"  {'LOE':>9} {'flights':>7} {'detected':>8} {'delay ms':>8} "
                     f"{'err after fault m (median/max)':>30} {'alt loss m (median/max)':>23} "
                     f"{'final m':>8} {'crashed':>7}")
        for label, _, grp in severity_groups(fl):
            d = [r["detection_delay"] * 1e3 for r in grp if r.get("detected")]
            errs = [r["tracking_max_after_fault"] for r in grp
                    if r.get("tracking_max_after_fault") is not None]
            finals = [r["tracking_final"] for r in grp if r.get("tracking_final") is not None]
            drops = [r["altitude_loss_after_fault"] for r in grp
                     if r.get("altitude_loss_after_fault") is not None]
            err = f"{fmt(_q(errs, .5))} / {fmt(_q(errs, 1.0))}"
            drop = f"{fmt(_q(drops, .5))} / {fmt(_q(drops, 1.0))}"
            lines.append(f"  {label:>9} {len(grp):>7} {_pct(_rate(grp)):>8} "
                         f"{fmt(_q(d, .5), '.0f'):>8} {err:>30} {drop:>23} {fmt(_q(finals, .5)):>8} "
                         f"{sum(r['status'] == 'crashed' for r in grp):>7}")
    fa = _false_alarm_flights(good)
    if fa:
        with_fa = [r for r in fa if r["false_alarm_time"] > 0]
        free = [r for r in fa if not faulty(r)]
        gust = [r for r in fa if _has_gust(r)]
        total = sum(r["false_alarm_time"] for r in fa)
        line = (f"false alarms (before the fault or in fault-free flights): {len(with_fa)} of "
                f"{len(fa)} flights ({_pct(len(with_fa) / len(fa))}), {total:.2f} s in all, max "
                f"{max(r['false_alarm_time'] for r in fa):.2f} s")
        parts = []
        if free:
            parts.append(f"fault-free flights {len(free)}, with an alarm "
                         f"{sum(r['false_alarm_time'] > 0 for r in free)}")
        if gust:
            parts.append(f"flights with a gust {len(gust)}, with a false alarm "
                         f"{sum(r['false_alarm_time'] > 0 for r in gust)}; without a gust "
                         f"{len(fa) - len(gust)}, with a false alarm "
                         f"{sum(r['false_alarm_time'] > 0 for r in fa if not _has_gust(r))}")
        lines.append(line)
        if parts:
            lines.append("  " + "; ".join(parts))
    blocks = list(dict.fromkeys(r.get("block") for r in rows))
    if len(blocks) > 1:
        for b in blocks:
            grp = [r for r in good if r.get("block") == b]
            fl_b = [r for r in grp if faulty(r)]
            det = [r["detection_delay"] * 1e3 for r in fl_b if r.get("detected")]
            fa_b = [r for r in grp if (r.get("false_alarm_time") or 0) > 0]
            lines.append(f"  block {b}: {len(grp)} flights, faulty {len(fl_b)}, detected "
                         f"{len(det)} ({_pct(len(det) / len(fl_b) if fl_b else None)}, "
                         f"median {fmt(_q(det, .5), '.0f')} ms), with a false alarm "
                         f"{len(fa_b)}, lost before a fault "
                         f"{sum(_lost_before_fault(r) for r in grp)}")
    lost = [r for r in good if _lost_before_fault(r)]
    if lost:
        lines.append(f"vehicles lost without a fault (or before it): {len(lost)}")
    for name in _threshold_factors(good):
        lines.append(f"trade-off {name} (detection / false alarms / lost before a fault): "
                     + "; ".join(f"{v:g}: {_pct(d)} / {_pct(f)} / {_pct(lo)}"
                                 for v, d, f, lo, _ in tradeoff(good, name)))
    for name in varied_factors(good):
        lines.append(format_study(study(rows, name), name))
    return "\n".join(lines)


def write_report(rows: Sequence[dict], out: str | Path, *, spec=None, result=None,
                 title: str | None = None) -> tuple[list[Path], str]:
    """Write the plots and summary.txt into ``out``; return (files, summary text)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    if title is None:
        title = spec.file.stem if spec is not None else out.name
    files: list[Path] = []
    good = _ran(rows)
    fl = [r for r in good if faulty(r)]
    groups = severity_groups(fl)

    def save(fig, name):
        fig.tight_layout()
        path = out / name
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)

    # detection delay per severity
    data = [([r["detection_delay"] * 1e3 for r in g if r.get("detected")], label, len(g))
            for label, _, g in groups]
    if any(d for d, _, _ in data):
        fig, ax = plt.subplots(figsize=(7, 4))
        pos = [i for i, (d, _, _) in enumerate(data) if d]
        ax.boxplot([data[i][0] for i in pos], positions=pos, widths=0.6)
        ax.set_xticks(range(len(data)))
        ax.set_xticklabels([f"{lab}\n{len(d)}/{n}" for d, lab, n in data], fontsize=8)
        ax.set_xlim(-0.5, len(data) - 0.5)
        ax.set_xlabel("loss of effectiveness (detected / flights)")
        ax.set_ylabel("detection delay, ms")
        flat = [x for d, _, _ in data for x in d if x > 0]
        if flat and max(flat) > 20 * min(flat):
            ax.set_yscale("log")
        ax.set_title(f"{title}: detection delay per severity")
        ax.grid(True, alpha=0.3)
        save(fig, "detection_delay.png")

    # detection rate against LOE
    if groups:
        fig, ax = plt.subplots(figsize=(7, 4))
        xs = [100 * c for _, c, _ in groups]
        ax.plot(xs, [100 * (_rate(g) or 0) for _, _, g in groups], "k-o", lw=2, label="all rotors")
        for rotor in sorted({r["fault.rotor"] for r in fl}):
            pts = [(100 * c, _rate([r for r in g if r["fault.rotor"] == rotor]))
                   for _, c, g in groups]
            pts = [(x, 100 * y) for x, y in pts if y is not None]
            if pts:
                ax.plot(*zip(*pts), "--.", alpha=0.7, label=f"rotor {rotor}")
        ax.set_xlabel("loss of effectiveness, %")
        ax.set_ylabel("detected (rotor isolated), %")
        ax.set_ylim(-5, 105)
        ax.set_title(f"{title}: detection rate")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        save(fig, "detection_rate.png")

    # false-alarm time per flight
    fa = _false_alarm_flights(good)
    if fa:
        fig, ax = plt.subplots(figsize=(7, 4))
        for sel, label, color in ((lambda r: not _has_gust(r), "no gust", "tab:blue"),
                                  (_has_gust, "gust", "tab:orange")):
            pts = [(i, r["false_alarm_time"]) for i, r in enumerate(fa) if sel(r)]
            if pts:
                n_any = sum(1 for _, y in pts if y > 0)
                ax.bar(*zip(*pts), color=color, width=1.0,
                       label=f"{label} ({n_any} of {len(pts)} with a false alarm)")
        ax.set_xlabel("flight (case order)")
        ax.set_ylabel("false-alarm time, s")
        ax.set_title(f"{title}: alarm time before the fault / in fault-free flights")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        save(fig, "false_alarms.png")

    # tracking error after the loss against fault time
    pts = [r for r in fl if r.get("tracking_max_after_fault") is not None]
    if pts:
        fig, ax = plt.subplots(figsize=(7, 4))
        ok = [r for r in pts if r["status"] == "completed"]
        lost = [r for r in pts if r["status"] == "crashed"]
        sc = ax.scatter([r["fault.time"] for r in ok], [r["tracking_max_after_fault"] for r in ok],
                        c=[100 * r["fault.loe"] for r in ok], cmap="viridis", vmin=0, vmax=100,
                        s=18)
        if lost:
            ax.scatter([r["fault.time"] for r in lost],
                       [r["tracking_max_after_fault"] for r in lost], marker="x", c="red",
                       s=30, label=f"crashed ({len(lost)})")
            ax.legend(fontsize=8)
        fig.colorbar(sc, ax=ax, label="loss of effectiveness, %")
        ax.set_xlabel("fault time, s")
        ax.set_ylabel("max tracking error after the fault, m")
        ax.set_yscale("log")
        ax.set_title(f"{title}: tracking after a loss")
        ax.grid(True, alpha=0.3, which="both")
        save(fig, "tracking_after_fault.png")

    # detection-threshold trade-off
    names = _threshold_factors(good)
    curves = [(n, [(v, d, f, lo) for v, d, f, lo, _ in tradeoff(good, n)
                   if d is not None and f is not None]) for n in names]
    curves = [(n, c) for n, c in curves if c]
    if curves:
        fig, axes = plt.subplots(1, 2, figsize=(10, 4.5), sharey=True)
        for name, c in curves:
            for ax, k in ((axes[0], 2), (axes[1], 3)):
                xs, ys = [100 * p[k] for p in c], [100 * p[1] for p in c]
                ax.plot(xs, ys, "-o", label=name)
                for p, x, y in zip(c, xs, ys):
                    ax.annotate(f"{p[0]:g}", (x, y), textcoords="offset points", xytext=(4, 4),
                                fontsize=7)
        axes[0].set_xlabel("false-alarm rate (flights with an alarm before a fault), %")
        axes[1].set_xlabel("flights lost before any fault, %")
        axes[0].set_ylabel("detection rate (faulty flights), %")
        for ax in axes:
            ax.set_xlim(-5, 105)
            ax.set_ylim(-5, 105)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
        fig.suptitle(f"{title}: threshold trade-off")
        save(fig, "threshold_tradeoff.png")

    for name in varied_factors(good):
        files.append(plot_study(study(rows, name), name, out, title))

    text = format_summary(rows, title, out,
                          ran=getattr(result, "ran", None),
                          skipped=getattr(result, "skipped", None),
                          wall_time=getattr(result, "wall_time", None))
    (out / "summary.txt").write_text(text + "\n", encoding="utf-8")
    files.append(out / "summary.txt")
    return files, text
