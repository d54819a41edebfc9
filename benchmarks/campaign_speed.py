"""Speed-up of a campaign on 2 local workers over 1: a 16-case sweep, run side by side; its
flights per minute; and (``--baseline REF``) flights per minute of another commit beside this
tree's.

    .venv/bin/python benchmarks/campaign_speed.py [--end S] [--workers N] [--baseline REF]
        [--repeat N]

The sweep: rotors 1-4 x loss of effectiveness 25/50/75/100 % at 4 s on the square course,
``--end`` s flights (default 12), in-process engine. Each run starts its own spawn pool (included
in its time, as in ``quadfdi sweep``) and writes into a fresh folder, so nothing is resumed.
Prints both wall times, the ratio and whether the two tables agree (they must). Target on a
2-core machine: >= 1.7x. With ``--baseline REF`` the 1-worker campaign runs under commit REF's
tree (exported by ``git archive``) and under this tree, alternating ``--repeat`` times (default
1) in child processes: flights per minute before and after, their ratio, and whether the two
tables agree.
"""
import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import sys

from quadfdi.orchestrator.campaign import TIMING_COLUMNS, run_campaign

sys.path.insert(0, str(Path(__file__).resolve().parent))
import baseline  # noqa: E402  (benchmarks/baseline.py)

ROOT = Path(__file__).resolve().parents[1]

_CAMPAIGN = """
import json, time
from quadfdi.orchestrator.campaign import TIMING_COLUMNS, run_campaign
t0 = time.perf_counter()
res = run_campaign({spec!r}, {folder!r}, workers=1, quiet=True, report=False)
wall = time.perf_counter() - t0
rows = [{{k: v for k, v in r.items() if k not in TIMING_COLUMNS}} for r in res.rows]
print(json.dumps({{"wall": wall, "cases": len(res.rows), "rows": repr(rows)}}))
"""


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
    ap.add_argument("--baseline", default=None, metavar="REF",
                    help="also compare flights per minute against this commit (e.g. main)")
    ap.add_argument("--repeat", type=int, default=1, help="runs per tree with --baseline (1)")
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
            print(f"  {60 * len(res.rows) / times[n]:.1f} flights/min")
        ratio = times[1] / times[args.workers]
        print(f"speed-up {args.workers} vs 1 workers: {ratio:.2f}x on {os.cpu_count()} cores "
              f"(tables identical: {tables[1] == tables[args.workers]})")
        same = tables[1] == tables[args.workers]
        if args.baseline:
            tree = baseline.export(args.baseline, d / "baseline")
            best: dict[str, dict] = {}
            for k in range(args.repeat):
                for who, t in (("before", tree), ("after", None)):
                    got = baseline.child(t, _CAMPAIGN.format(spec=str(path),
                                                             folder=str(d / f"{who}{k}")))
                    if who not in best or got["wall"] < best[who]["wall"]:
                        best[who] = got
            b, a = best["before"], best["after"]
            print(f"1 worker, before = {args.baseline}: {60 * b['cases'] / b['wall']:.1f} "
                  f"flights/min; after = this tree: {60 * a['cases'] / a['wall']:.1f} "
                  f"flights/min; after / before = {b['wall'] / a['wall']:.2f}x "
                  f"(tables identical: {a['rows'] == b['rows']})")
            same = same and a["rows"] == b["rows"]
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
