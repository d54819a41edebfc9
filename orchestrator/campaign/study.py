"""Fault-detection statistics against a varied parameter: a table and a plot per factor.

For every component parameter a campaign varies (``sensors.scale``, ``sensors.latency``,
``plant.m_body``, ...; the detector's thresholds have their own trade-off plot in :mod:`.report`)
and each block of the spec, per value of the factor:

* the false-alarm rate: the share of flights with an alarm before their fault (or at all, when
  fault-free), with its 95 % Clopper-Pearson interval (``scipy.stats.beta``);
* the detection rate over the faulty flights (a rotor isolated after the onset), the share
  isolated on the right rotor, and the detection delay (median, 90th percentile, largest);
* the flights lost (crashed) and the cases that failed or are pending (left out of the rates).

:func:`study` computes it, :func:`format_study` prints it, :func:`plot_study` draws it.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

from ..text import fmt

__all__ = ["varied_factors", "study", "format_study", "plot_study", "rate_interval", "faulty",
           "quantile"]

_SPECIAL_PREFIXES = ("fault.", "gust.")


def rate_interval(k: int, n: int, level: float = 0.95) -> tuple[float, float] | None:
    """The Clopper-Pearson interval of a rate k/n at ``level`` (None without flights)."""
    if n == 0:
        return None
    from scipy.stats import beta

    a = (1.0 - level) / 2.0
    lo = 0.0 if k == 0 else float(beta.ppf(a, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1.0 - a, k + 1, n - k))
    return lo, hi


def varied_factors(rows: Sequence[dict], prefix: str | None = None,
                   exclude: tuple[str, ...] = ("detector.",)) -> list[str]:
    """The component-parameter factors (those starting with ``prefix`` if given, else all but
    ``exclude``) that take more than one value within a block: a value a block fixes is the
    block's condition, which the per-block lines already tell apart."""
    if not rows:
        return []
    names = [k for k in rows[0] if "." in k and not k.startswith(_SPECIAL_PREFIXES)
             and (k.startswith(prefix) if prefix else not k.startswith(exclude))]
    blocks: dict = {}
    for r in rows:
        blocks.setdefault(r.get("block"), []).append(r)
    return [n for n in names
            if any(len({r.get(n) for r in grp if r.get(n) is not None}) > 1
                   for grp in blocks.values())]


def faulty(row: dict) -> bool:
    """The flight had a fault: fault.rotor > 0, fault.loe > 0, and it lasted to the onset."""
    r, t, a = row.get("fault.rotor"), row.get("fault.time"), row.get("fault.loe")
    if not (bool(r) and t is not None and a is not None and a > 0):
        return False
    stop = row.get("stop_time")
    return stop is None or stop >= t


def quantile(values: Sequence[float], q: float) -> float | None:
    """The ``q`` quantile of ``values`` (linear between order statistics), None when empty."""
    if not values:
        return None
    v = sorted(values)
    pos = q * (len(v) - 1)
    lo = math.floor(pos)
    hi = min(lo + 1, len(v) - 1)
    return v[lo] + (v[hi] - v[lo]) * (pos - lo)


def study(rows: Sequence[dict], factor: str) -> list[dict]:
    """One entry per (block, value of ``factor``), in the order they first appear."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        if r.get(factor) is not None:
            groups.setdefault((r.get("block"), r[factor]), []).append(r)
    out = []
    blocks = list(dict.fromkeys(r.get("block") for r in rows))
    for (block, value), grp in sorted(groups.items(),
                                      key=lambda kv: (blocks.index(kv[0][0]), kv[0][1])):
        ran = [r for r in grp if r.get("status") in ("completed", "crashed")]
        with_fa = [r for r in ran if r.get("false_alarm_time") is not None]
        n_fa = sum(r["false_alarm_time"] > 0 for r in with_fa)
        hit = [r for r in ran if faulty(r)]
        det = [r for r in hit if r.get("detected")]
        right = [r for r in det if r.get("isolation_correct")]
        delays = [1e3 * r["detection_delay"] for r in det]
        out.append({
            "block": block, "value": value, "flights": len(ran),
            "skipped": len(grp) - len(ran),
            "fa_flights": len(with_fa), "false_alarms": n_fa,
            "fa_rate": n_fa / len(with_fa) if with_fa else None,
            "fa_interval": rate_interval(n_fa, len(with_fa)),
            "faulty": len(hit), "detected": len(det), "right_rotor": len(right),
            "detection_rate": len(det) / len(hit) if hit else None,
            "detection_interval": rate_interval(len(det), len(hit)),
            "delay_median": quantile(delays, 0.5), "delay_p90": quantile(delays, 0.9),
            "delay_max": max(delays) if delays else None,
            "crashed": sum(r.get("status") == "crashed" for r in ran),
        })
    return out


def _pct(x, interval=None) -> str:
    if x is None:
        return "-"
    text = f"{100 * x:.0f} %"
    if interval is not None:
        text += f" [{100 * interval[0]:.0f}-{100 * interval[1]:.0f}]"
    return text


def format_study(table: Sequence[dict], factor: str) -> str:
    """The table as text: one line per (block, value)."""
    head = (f"{'block':<24} {factor:>16} {'flights':>7} {'false alarms (95 % CI)':>22} "
            f"{'detected (95 % CI)':>20} {'right':>6} {'delay ms median/90 %/max':>25} "
            f"{'lost':>4}")
    lines = [f"against {factor}:", head]
    for e in table:
        delays = (f"{fmt(e['delay_median'], '.0f')} / {fmt(e['delay_p90'], '.0f')} / "
                  f"{fmt(e['delay_max'], '.0f')}")
        fa = (f"{e['false_alarms']}/{e['fa_flights']} "
              f"{_pct(e['fa_rate'], e['fa_interval'])}") if e["fa_flights"] else "-"
        det = (f"{e['detected']}/{e['faulty']} "
               f"{_pct(e['detection_rate'], e['detection_interval'])}") if e["faulty"] else "-"
        lines.append(f"{str(e['block']):<24} {e['value']:>16g} {e['flights']:>7} {fa:>22} "
                     f"{det:>20} {e['right_rotor']:>6} {delays:>25} {e['crashed']:>4}"
                     + (f"  ({e['skipped']} failed or pending)" if e["skipped"] else ""))
    return "\n".join(lines)


def plot_study(table: Sequence[dict], factor: str, out: Path, title: str = "") -> Path:
    """``factor_<name>.png``: false-alarm and detection rates (with their intervals) and the
    detection delay against the factor, one line per block."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4.2), layout="constrained")
    FigureCanvasAgg(fig)
    rates, delay = fig.subplots(1, 2)
    for i, block in enumerate(dict.fromkeys(e["block"] for e in table)):
        rows = [e for e in table if e["block"] == block]
        xs = [e["value"] for e in rows]
        for key, ci, style, label in (("fa_rate", "fa_interval", "--", "false alarms"),
                                      ("detection_rate", "detection_interval", "-",
                                       "detected")):
            pts = [(x, e[key], e[ci]) for x, e in zip(xs, rows) if e[key] is not None]
            if not pts:
                continue
            x, y, c = zip(*pts)
            err = [[100 * (v - lo) for v, (lo, _) in zip(y, c)],
                   [100 * (hi - v) for v, (_, hi) in zip(y, c)]]
            rates.errorbar(x, [100 * v for v in y], yerr=err, fmt=style + "o", capsize=3,
                           color=f"C{i}", label=f"{block}: {label}")
        pts = [(x, e["delay_median"], e["delay_max"]) for x, e in zip(xs, rows)
               if e["delay_median"] is not None]
        if pts:
            x, med, mx = zip(*pts)
            delay.plot(x, med, "-o", color=f"C{i}", label=f"{block}: median")
            delay.plot(x, mx, ":^", color=f"C{i}", label=f"{block}: largest")
    rates.set_xlabel(factor)
    rates.set_ylabel("flights, %")
    rates.set_ylim(-5, 105)
    rates.grid(True, alpha=0.3)
    rates.legend(fontsize=7)
    delay.set_xlabel(factor)
    delay.set_ylabel("detection delay, ms")
    delay.grid(True, alpha=0.3)
    delay.legend(fontsize=7)
    fig.suptitle(f"{title}: false alarms, detection and delay against {factor}")
    path = Path(out) / f"factor_{factor.replace('.', '_')}.png"
    fig.savefig(path, dpi=110)
    return path
