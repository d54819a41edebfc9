"""Speed-up of a campaign on 2 local workers over 1: a 16-case sweep, run side by side.

    .venv/bin/python benchmarks/campaign_speed.py [--end S] [--workers N]

The sweep: rotors 1-4 x loss of effectiveness 25/50/75/100 % at 4 s on the square course,
``--end`` s flights (default 12), in-process engine. Each run starts its own spawn pool (included
in its time, as in ``quadfdi sweep``) and writes into a fresh folder, so nothing is resumed.
Prints both wall times, the ratio and whether the two tables agree (they must). Target on a
2-core machine: >= 1.7x.
"""
import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from quadfdi.orchestrator.campaign import TIMING_COLUMNS, run_campaign

ROOT = Path(__file__).resolve().parents[1]


def spec(folder: Path, end: float) -> Path:
    path = folder / "speed.json"
    path.write_text(json.dumps({
        "description": "16 cases for the speed benchmark",
        "base": str(ROOT / "ssp" / "scenarios" / "square_nominal.json"),
        "seed": 1, "end": end,
        "grid": {"fault.rotor": [1, 2, 3, 4], "fault.loe": [0.25, 0.5, 0.75, 1.0]},
        "fixed": {"fault.time": 4.0}}), encoding="utf-8")
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--end", type=float, default=12.0, help="flight length, s (default 12)")
    ap.add_argument("--workers", type=int, default=2, help="the parallel run's workers (2)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        path = spec(d, args.end)
        times, tables = {}, {}
        for n in (1, args.workers):
            t0 = time.perf_counter()
            res = run_campaign(path, d / f"w{n}", workers=n, quiet=True, report=False)
            times[n] = time.perf_counter() - t0
            tables[n] = [{k: v for k, v in r.items() if k not in TIMING_COLUMNS}
                         for r in res.rows]
            sim = sum(r["wall_time"] for r in res.rows)
            print(f"{n} worker{'s' if n > 1 else ' '}: {len(res.rows)} cases of {args.end:g} s "
                  f"in {times[n]:6.2f} s wall ({sim:6.2f} s of case time, "
                  f"{len(res.rows) / times[n]:.2f} cases/s)")
    ratio = times[1] / times[args.workers]
    print(f"speed-up {args.workers} vs 1 workers: {ratio:.2f}x on {os.cpu_count()} cores "
          f"(tables identical: {tables[1] == tables[args.workers]})")
    return 0 if tables[1] == tables[args.workers] else 1


if __name__ == "__main__":
    raise SystemExit(main())
