"""cosim against in-process, in short alternating pairs: the median of the pairs' ratios.

    .venv/bin/python benchmarks/engine_pairs.py [SCENARIO] [--steps N] [--pairs P]

On a machine whose speed drifts by 1.5-2x within minutes (the project's shared 2-core VM), the
fastest of a few long runs per engine compares figures taken minutes apart. Here the two
engines alternate in ``P`` pairs of ``N``-step runs (default 15 pairs of 4000 steps, the
scenario's events within them included), each run in this process and timed from its first
observation to its end (the stepping with a recorder of every output; the slaves'
initialization and the FMUs' instantiation are not in it), and the ratio is taken within each
pair, where the machine had one speed. Prints per engine the fastest and the median us per
step, and the median and quartiles of cosim / in-process.
"""
from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from quadfdi.orchestrator.observers import Recorder
from quadfdi.orchestrator.run import build_master
from quadfdi.orchestrator.scenario import load_scenario

DEFAULT = Path(__file__).resolve().parents[1] / "ssp" / "scenarios" / "square_rotor2_loss.json"


class _Start:
    """An observer that notes when the stepping starts (its first observation, t_0)."""

    t0 = 0.0

    def start(self, info) -> None:
        pass

    def observe(self, k, t, outputs) -> None:
        if k == 0:
            self.t0 = time.perf_counter()

    def finish(self, result) -> None:
        pass


def per_step(sc, engine: str, n: int) -> float:
    """us per step of ``n`` steps of ``sc`` on ``engine``, stepping only."""
    master = build_master(sc, engine=engine)
    start = _Start()
    events = [e for e in sc.events if e.step < n]
    master.run(n, events, [Recorder(), start])
    return (time.perf_counter() - start.t0) / n * 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default=str(DEFAULT))
    ap.add_argument("--steps", type=int, default=4000, help="steps per run (4000)")
    ap.add_argument("--pairs", type=int, default=15, help="pairs of runs (15)")
    args = ap.parse_args(argv)
    sc = load_scenario(args.scenario)
    n = min(args.steps, sc.n_steps)
    per_step(sc, "cosim", 10)  # the FMUs built and every import done before timing
    inp, cos = [], []
    for _ in range(args.pairs):
        inp.append(per_step(sc, "inprocess", n))
        cos.append(per_step(sc, "cosim", n))
    ratios = [c / i for c, i in zip(cos, inp)]
    q1, _, q3 = statistics.quantiles(ratios, n=4)
    print(f"{args.pairs} pairs of {n} steps of {Path(args.scenario).name}, stepping only:")
    for name, v in (("in-process", inp), ("cosim", cos)):
        print(f"  {name:<11} fastest {min(v):6.1f} us/step ({sc.step_size * 1e6 / min(v):5.1f}x "
              f"real time), median {statistics.median(v):6.1f} us/step")
    print(f"  cosim / in-process: median {statistics.median(ratios):.2f}, quartiles "
          f"{q1:.2f}-{q3:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
