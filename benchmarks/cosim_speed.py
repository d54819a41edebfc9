"""Speed of the FMU co-simulation: our master (cosim and inprocess engines) and libcosim, side by
side in one run on one scenario, and where the time of the cosim run goes.

    .venv/bin/python benchmarks/cosim_speed.py [SCENARIO] [--fmu-dir DIR] [--profile-seconds S]

Default scenario: ssp/scenarios/square_rotor2_loss.json (square course, rotor 2 lost at 3 s,
20 s at 1 ms). Every engine records every output at every step (our master's Recorder,
libcosim's time-series observer). "run" is initialization plus stepping (our master's
``wall_time``; for libcosim the stepping calls, which include its initialization, and the reading
of the recorded samples); "load" is loading the FMUs before that. The profile is cProfile on a
copy of the scenario cut to ``--profile-seconds`` (default 4 s, the loss included); cProfile
slows the Python parts, so read its shares, not its times.
"""
from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import pstats
import re
import shutil
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from quadfdi.fmus.build import build_fmus
from quadfdi.orchestrator.errors import SlaveError
from quadfdi.orchestrator.libcosim_reference import LibcosimRun, assemble_system
from quadfdi.orchestrator.run import run_scenario
from quadfdi.orchestrator.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "ssp" / "scenarios" / "square_rotor2_loss.json"


def master_run(scenario: Path, engine: str, fmu_dir: Path, out: Path) -> dict:
    t0 = time.perf_counter()
    rep = run_scenario(scenario, engine=engine, out=out, quiet=True, plots=False,
                       fmu_dir=fmu_dir)
    rep["total"] = time.perf_counter() - t0  # also loading and writing results.csv
    return rep


def libcosim_run(scenario: Path, system: Path) -> dict:
    sc = load_scenario(scenario)
    t0 = time.perf_counter()
    run = LibcosimRun(system, sc)
    t1 = time.perf_counter()
    out = {"load": t1 - t0, "steps": sc.n_steps, "status": "completed", "error": None}
    try:
        times, _ = run.run()
        out["stop_time"] = times[-1]
    except SlaveError as e:
        out.update(status="failed", error=str(e), stop_time=e.time,
                   steps=round(e.time / sc.step_size))
    finally:
        out["run"] = time.perf_counter() - t1
        run.close()
    return out


def _group(filename: str) -> str:
    m = re.search(r"quadfdi-(\w+?)-[^/]*/", filename)
    if m:  # the FMU's own Python (its copy of components/ and the support module)
        return f"FMU {m.group(1)} (model and FMU wrapper code)"
    if "pythonfmu" in filename:
        return "pythonfmu glue"
    for part in ("fmu_slave.py", "master.py", "observers.py"):
        if filename.endswith(part):
            return f"orchestrator/{part}"
    if "fmpy" in filename:
        return "fmpy"
    return "other (builtins, ...)"


def profile_cosim(scenario: Path, seconds: float, fmu_dir: Path, work: Path) -> str:
    data = json.loads(scenario.read_text())
    data["end"] = min(float(data.get("end", seconds)), seconds)
    data.setdefault("system", str(load_scenario(scenario).system_path))
    cut = work / "profile.json"
    cut.write_text(json.dumps(data))
    prof = cProfile.Profile()
    prof.enable()
    run_scenario(cut, engine="cosim", quiet=True, plots=False, fmu_dir=fmu_dir)
    prof.disable()
    st = pstats.Stats(prof)
    total = sum(v[2] for v in st.stats.values())
    groups: dict[str, float] = defaultdict(float)
    for (filename, _, _), v in st.stats.items():
        groups[_group(filename)] += v[2]
    text = io.StringIO()
    print(f"profile of the cosim run, first {data['end']:g} s (cProfile, own time by part):",
          file=text)
    for name, tt in sorted(groups.items(), key=lambda kv: -kv[1]):
        print(f"  {tt / total:6.1%}  {name}", file=text)
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(12)
    lines = [ln for ln in buf.getvalue().splitlines() if ln.strip()]
    start = next(i for i, ln in enumerate(lines) if ln.lstrip().startswith("ncalls"))
    print("  top entries by own time:", file=text)
    for ln in lines[start:start + 13]:
        ln = re.sub(r"/\S*/quadfdi-\w+?-\w+/resources/(?:\S*/)?(\w+\.py)", r"FMU:\1", ln)
        ln = re.sub(r"/\S*/site-packages/", "", ln).replace(str(ROOT) + "/", "")
        print("   " + ln, file=text)
    return text.getvalue()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default=str(DEFAULT))
    ap.add_argument("--fmu-dir", help="built FMUs (default: build them into a temporary folder)")
    ap.add_argument("--profile-seconds", type=float, default=4.0)
    args = ap.parse_args(argv)
    scenario = Path(args.scenario).resolve()
    sc = load_scenario(scenario)
    work = Path(tempfile.mkdtemp(prefix="quadfdi-bench-"))
    try:
        fmu_dir = Path(args.fmu_dir) if args.fmu_dir else work / "fmus"
        if not args.fmu_dir:
            build_fmus(fmu_dir)
        system = assemble_system(fmu_dir, dest=work / "system", ssd=sc.system.ssd_path)
        print(f"scenario: {scenario.name} ({sc.description}), {sc.n_steps} steps of "
              f"{sc.step_size * 1e3:g} ms = {sc.end:g} s; every output recorded at every step; "
              f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} before the runs")
        cos = master_run(scenario, "cosim", fmu_dir, work / "cosim")
        inp = master_run(scenario, "inprocess", fmu_dir, work / "inprocess")
        lc = libcosim_run(scenario, system)
        rows = [("our master, inprocess", inp["wall_time"], inp["steps"], inp["status"], None),
                ("our master, cosim (fmpy)", cos["wall_time"], cos["steps"], cos["status"], None),
                ("libcosim (libcosimpy)", lc["run"], lc["steps"], lc["status"], lc["load"])]
        print(f"{'engine':<26}{'run s':>9}{'us/step':>10}{'x real time':>13}  status")
        for name, wall, steps, status, load in rows:
            sim = steps * sc.step_size
            extra = f" (+{load:.2f} s loading)" if load is not None else ""
            print(f"{name:<26}{wall:9.2f}{wall / max(steps, 1) * 1e6:10.0f}"
                  f"{sim / wall:13.2f}  {status} at {sim:g} s{extra}")
        per = {n: w / max(s, 1) for n, w, s, _, _ in rows}
        c, i, l = (per["our master, cosim (fmpy)"], per["our master, inprocess"],
                   per["libcosim (libcosimpy)"])
        print(f"ratios per step: cosim / inprocess = {c / i:.2f}, libcosim / cosim = {l / c:.2f}, "
              f"libcosim / inprocess = {l / i:.2f}")
        print(f"real-time factor of cosim: {cos['real_time_factor']:.2f} (simulated s per wall s)")
        if lc["error"]:
            print(f"libcosim did not finish: {lc['error']}")
            print(f"  libcosim extrapolated to {sc.end:g} s at its measured per-step cost: "
                  f"{l * sc.n_steps:.2f} s")
        print(profile_cosim(scenario, args.profile_seconds, fmu_dir, work), end="")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
