"""The paper's cases (§5) as one command: run each scenario, print one table.

``quadfdi cases [--engine inprocess] [--workers N]`` runs the scenarios in ``ssp/scenarios/``
that reproduce Figs. 10-12 at the default (motion-capture) sensors, a total loss with ideal,
twice as noisy, 10 ms late and outdoor sensors, and a total loss of each rotor in a hover 1 m
above the ground, and prints, per case, the detection delay, the
alarms, the tracking errors and the spin rate; the tests assert the targets on the same
summaries.
"""
from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

from .paths import SCENARIO_DIR as SCENARIOS
from .text import fmt

__all__ = ["CASES", "SCENARIOS", "run_cases", "format_table", "predicted_spin_rate",
           "create_command_parser"]

#: (name, scenario file) in the order of the paper's figures
CASES = (
    ("nominal", "square_nominal.json"),
    ("LOE 20 % rotor 2", "square_rotor2_loe20.json"),
    ("LOE 60 % rotor 2", "square_rotor2_loe60.json"),
    ("loss rotor 1", "square_rotor1_loss.json"),
    ("loss rotor 2", "square_rotor2_loss.json"),
    ("loss rotor 3", "square_rotor3_loss.json"),
    ("loss rotor 4", "square_rotor4_loss.json"),
    ("gust", "square_gust.json"),
    ("gust + loss rotor 2", "square_gust_rotor2_loss.json"),
    ("hover, loss rotor 2", "hover_rotor2_loss.json"),
    # the same world without noise, and the other sensors (the sensor issue)
    ("ideal: loss rotor 2", "square_rotor2_loss_ideal.json"),
    ("ideal: hover, loss 2", "hover_rotor2_loss_ideal.json"),
    ("2x noise: loss rotor 2", "square_rotor2_loss_noise2x.json"),
    ("10 ms: loss rotor 2", "square_rotor2_loss_latency10.json"),
    ("outdoor: nominal", "square_nominal_outdoor.json"),
    ("outdoor: loss rotor 2", "square_rotor2_loss_outdoor.json"),
    # the recovery issue: a total loss in a hover 1 m above the ground
    ("hover 1 m, loss rotor 1", "hover_1m_rotor1_loss.json"),
    ("hover 1 m, loss rotor 2", "hover_1m_rotor2_loss.json"),
    ("hover 1 m, loss rotor 3", "hover_1m_rotor3_loss.json"),
    ("hover 1 m, loss rotor 4", "hover_1m_rotor4_loss.json"),
    ("hover 1 m, 2, by hand 50 ms", "hover_1m_rotor2_loss_engaged_50ms.json"),
)


def predicted_spin_rate(plant_params=None) -> float:
    """Steady yaw rate after a total loss, rad/s: the two loaded rotors carry m g and their
    reaction torque mu m g is balanced by the yaw damping (:mod:`..components.airframe`)."""
    from ..components.airframe import HUMMINGBIRD

    p = plant_params or HUMMINGBIRD
    return p.mu * p.mass * p.g / p.drag_r


def _one(args) -> dict:
    from .run import run_scenario

    path, engine = args
    return run_scenario(path, engine=engine, quiet=True, plots=False)


def run_cases(engine: str = "inprocess", workers: int = 2, cases=CASES) -> dict[str, dict]:
    """{case name: summary} for every case, run on ``workers`` processes."""
    jobs = [(str(SCENARIOS / f), engine) for _, f in cases]
    if workers <= 1:
        results = [_one(j) for j in jobs]
    else:
        # fresh interpreters (see fmus/build.py on FMU module names)
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            results = list(pool.map(_one, jobs))
    return {name: r for (name, _), r in zip(cases, results)}


def format_table(results: dict[str, dict]) -> str:
    head = (f"{'case':<27} {'status':<9} {'delay ms':>8} {'rotor':>5} {'alarms':>6} "
            f"{'last off s':>10} {'rms m':>7} {'max m':>7} {'after m':>7} {'final m':>8} "
            f"{'spin rad/s':>10} {'alt loss m':>10}")
    lines = [head, "-" * len(head)]
    for name, s in results.items():
        det = s.get("detection") or {}
        alarms = s.get("alarms") or []
        last = alarms[-1][1] if alarms else None
        tr = s.get("tracking") or {}
        spin = (s.get("spin_rate") or {}).get("mean_last_2s")
        drop = (s.get("altitude") or {}).get("loss_after_fault")
        lines.append(
            f"{name:<27} {s['status']:<9} {fmt(det.get('delay') and det['delay'] * 1e3, '.0f'):>8} "
            f"{det.get('rotor', '-')!s:>5} {len(alarms):>6} "
            f"{('on' if alarms and last is None else fmt(last, '.2f')):>10} "
            f"{fmt(tr.get('rms')):>7} {fmt(tr.get('max')):>7} {fmt(tr.get('max_after_fault')):>7} "
            f"{fmt(tr.get('final'), '.4f'):>8} {fmt(spin, '.1f'):>10} {fmt(drop):>10}")
    lines.append(f"predicted steady spin after a total loss: {predicted_spin_rate():.1f} rad/s "
                 "(mu m g / yaw damping)")
    return "\n".join(lines)


def create_command_parser(parser) -> None:
    """``quadfdi cases [--engine ...] [--workers N]``: the options map onto :func:`run_cases`."""
    parser.add_argument("--engine", default="inprocess", choices=("inprocess", "cosim"),
                        help="inprocess (default) or cosim")
    parser.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    parser.set_defaults(command=command)


def command(args) -> int:
    """0 every case completed, 1 otherwise."""
    results = run_cases(args.engine, args.workers)
    print(format_table(results))
    return 0 if all(r["status"] == "completed" for r in results.values()) else 1
