"""Speed of the FMU co-simulation: our master (cosim and inprocess engines) and libcosim, side by
side in one run on one scenario, the whole ``quadfdi run`` by phase, where the time of the cosim
run goes, and (``--baseline REF``) the same against another commit.

    .venv/bin/python benchmarks/cosim_speed.py [SCENARIO] [--fmu-dir DIR] [--end S]
        [--profile-seconds S] [--baseline REF] [--repeat N] [--step-size NAME=S ...]

``--end`` cuts or extends the scenario (default: its own end). The whole run is ``quadfdi run
SCENARIO --out DIR`` (what the executable calls) after its imports: the FMUs' staleness check
(cosim), stepping, results.csv, summary, plots (where a helper process draws them, "plots" is
what the run waits for it after writing results.csv); its ratio to the stepping alone is
printed per engine, and "process" is the child process from its start to its exit. With
``--baseline REF`` (a commit, e.g. ``main``) that commit's tree is exported (``git archive``),
its FMUs built by its own code, and both trees' whole runs alternate ``--repeat`` times (default
2) in child processes: before / after per phase with ratios ("process" also counts the
interpreter's start and the imports).

With ``--step-size trajectory=0.01`` (repeatable) the three engines also run a multi-rate copy
of the system (that component steps every n base steps: the SSD's ``osp:StepSizeHint``, which
libcosim reads too), side by side with the single-rate runs, and the ratios multi-rate /
single-rate are printed.

The engine table: our master's in-process, cosim, cosim with the FMUs' direct lane switched
off (``QUADFDI_FMU_LANE=0``: every FMI call through pythonfmu's layer, as before the lane; see
docs/fmus.md), cosim with the master's compiled Jacobi step switched off
(:mod:`quadfdi.orchestrator.kernel`: every FMI call through the slaves' ctypes calls, as
before the kernel) and in-process with the components' compiled twins switched off
(:mod:`quadfdi.components.compiled`: every component in Python) alternate ``--engine-repeat``
times (default 2) and the fastest of each is kept; libcosim runs once.

Default scenario: ssp/scenarios/square_rotor2_loss.json (square course, rotor 2 lost at 3 s,
20 s at 1 ms). Every engine records every output at every step (our master's Recorder,
libcosim's time-series observer). "run" is our master's ``wall_time`` (the slaves'
initialization, the stepping and their termination: for cosim also the FMUs' instantiation and
the removal of their unpacked files) and, for libcosim, the stepping calls (which include its
initialization) and the reading of the recorded samples; "stepping us" is our master's loop
alone, per step; "load" is loading the FMUs before that. The profile is cProfile on a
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
import statistics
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
from quadfdi.orchestrator.system.stepsizes import step_size_argument, write_system

sys.path.insert(0, str(Path(__file__).resolve().parent))
import baseline  # noqa: E402  (benchmarks/baseline.py)

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "ssp" / "scenarios" / "square_rotor2_loss.json"

# one whole run, timed by phase (run inside a child process under either tree)
_WHOLE = """
import json, sys, time
import quadfdi.orchestrator.run as R
import quadfdi.orchestrator.plots as P
acc = {{"prepare": 0.0, "csv": 0.0, "plots": 0.0}}
def timed(mod, name, key):
    f = getattr(mod, name)
    def g(*a, **k):
        t = time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            acc[key] += time.perf_counter() - t
    setattr(mod, name, g)
timed(R, "prepare_fmus", "prepare"); timed(P, "write_plots", "plots")
if hasattr(R, "write_csv"):  # a tree that writes results.csv after the run
    timed(R, "write_csv", "csv")
else:  # results.csv written while the run steps: "csv" is the wait for its last rows
    import quadfdi.orchestrator.observers.recorder as REC
    timed(REC.CsvStream, "close", "csv")
try:  # a tree whose plots are drawn by a helper process: "plots" is the wait for it
    import quadfdi.orchestrator.plot_process as PP
    timed(PP.PlotProcess, "result", "plots")
except ImportError:
    pass
import quadfdi.orchestrator.cli as C
argv = ["run", {scenario!r}, "--engine", {engine!r}, "--out", {out!r}, "--quiet",
        "--fmu-dir", {fmu!r}]
sys.argv = ["quadfdi", *argv]
t0 = time.perf_counter()
code = C.console() if hasattr(C, "console") else C.main(argv)  # what the executable runs
r = json.load(open({out!r} + "/summary.json"))
acc.update(total=time.perf_counter() - t0, stepping=r["wall_time"], steps=r["steps"],
           status=r["status"])
print(json.dumps(acc))
"""


def whole_run(tree, scenario: Path, engine: str, fmu_dir: Path, out: Path) -> dict:
    """One whole run in a child process under ``tree`` (None: this checkout), by phase, s."""
    t0 = time.perf_counter()
    got = baseline.child(tree, _WHOLE.format(scenario=str(scenario), engine=engine,
                                             out=str(out), fmu=str(fmu_dir)))
    got["process"] = time.perf_counter() - t0
    return got


def cut(scenario: Path, end: float | None, work: Path) -> Path:
    """The scenario with ``end`` s (None: unchanged), as a file in ``work``."""
    if end is None:
        return scenario
    data = json.loads(scenario.read_text())
    data["end"] = end
    data.setdefault("system", str(load_scenario(scenario).system_path))
    path = work / f"{scenario.stem}_{end:g}s.json"
    path.write_text(json.dumps(data))
    return path


_PHASES = ("prepare", "stepping", "csv", "plots", "total", "process")


def print_whole(rows: dict) -> None:
    print(f"{'whole run, s':<22}" + "".join(f"{p:>10}" for p in _PHASES)
          + f"{'total/stepping':>16}{'process/stepping':>18}")
    for name, r in rows.items():
        print(f"{name:<22}" + "".join(f"{r[p]:10.2f}" for p in _PHASES)
              + f"{r['total'] / r['stepping']:16.2f}{r['process'] / r['stepping']:18.2f}")


def master_run(scenario: Path, engine: str, fmu_dir: Path, out: Path) -> dict:
    """One run of our master; ``wall_time`` is the run's own (initialization, stepping and the
    slaves' termination: for cosim the FMUs' instantiation and their unpacked files' removal),
    ``loop`` the stepping alone (Master._loop, observers included)."""
    from quadfdi.orchestrator import master

    loop = [0.0]
    inner = master.Master._loop

    def timed(self, *a, **k):
        t = time.perf_counter()
        try:
            return inner(self, *a, **k)
        finally:
            loop[0] = time.perf_counter() - t

    master.Master._loop = timed
    t0 = time.perf_counter()
    try:
        rep = run_scenario(scenario, engine=engine, out=out, quiet=True, plots=False,
                           fmu_dir=fmu_dir)
    finally:
        master.Master._loop = inner
    rep["total"] = time.perf_counter() - t0  # also loading and writing results.csv
    rep["loop"] = loop[0]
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
    for part in ("slaves/fmu.py", "master.py", "observers/recorder.py", "fmus/build.py"):
        if filename.endswith(part):
            return f"orchestrator/{part}" if part != "fmus/build.py" else part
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


def lane_off_run(scenario: Path, fmu_dir: Path, out: Path) -> dict:
    """A cosim run with the native layer's direct lane switched off (docs/fmus.md): every FMI
    call through pythonfmu's layer. Each run extracts its FMUs anew, so their libraries are
    loaded again and read the switch."""
    old = os.environ.get("QUADFDI_FMU_LANE")
    os.environ["QUADFDI_FMU_LANE"] = "0"
    try:
        return master_run(scenario, "cosim", fmu_dir, out)
    finally:
        if old is None:
            os.environ.pop("QUADFDI_FMU_LANE", None)
        else:
            os.environ["QUADFDI_FMU_LANE"] = old


def kernel_off_run(scenario: Path, fmu_dir: Path, out: Path) -> dict:
    """A cosim run with the master's compiled Jacobi step switched off
    (quadfdi.orchestrator.kernel: every FMI call through the slaves' ctypes calls)."""
    from quadfdi.orchestrator import kernel

    old, kernel.ENABLED = kernel.ENABLED, False
    try:
        return master_run(scenario, "cosim", fmu_dir, out)
    finally:
        kernel.ENABLED = old


def twins_off_run(scenario: Path, fmu_dir: Path, out: Path) -> dict:
    """An in-process run with the components' compiled twins switched off
    (quadfdi.components.compiled: the plant's and the detector's arithmetic in Python)."""
    from quadfdi.components import compiled

    old, compiled.NATIVE = compiled.NATIVE, False
    try:
        return master_run(scenario, "inprocess", fmu_dir, out)
    finally:
        compiled.NATIVE = old


def engine_rows(scenario: Path, sc, fmu_dir: Path, system: Path, work: Path,
                skip_libcosim: bool, best_of: int = 2) -> dict:
    """Run and print the engines on ``scenario`` (our master's three runs alternating,
    ``best_of`` times each, the fastest kept); ``{engine: s per step}``."""
    runs: dict[str, list] = defaultdict(list)
    for _ in range(max(best_of, 1)):
        runs["cos"].append(master_run(scenario, "cosim", fmu_dir, work / "cosim"))
        runs["inp"].append(master_run(scenario, "inprocess", fmu_dir, work / "inprocess"))
        runs["off"].append(lane_off_run(scenario, fmu_dir, work / "cosim-lane-off"))
        runs["ker"].append(kernel_off_run(scenario, fmu_dir, work / "cosim-kernel-off"))
        runs["py"].append(twins_off_run(scenario, fmu_dir, work / "inprocess-python"))
    cos, inp, off, ker, py = (min(runs[k], key=lambda r: r["wall_time"])
                              for k in ("cos", "inp", "off", "ker", "py"))
    lc = None if skip_libcosim else libcosim_run(scenario, system)
    ours = {"our master, inprocess": inp, "our master, cosim (fmpy)": cos,
            "cosim, lane off": off, "cosim, kernel off": ker, "inprocess, twins off": py}
    rows = [(name, r["wall_time"], r["steps"], r["status"], None) for name, r in ours.items()]
    if lc is not None:
        rows.append(("libcosim (libcosimpy)", lc["run"], lc["steps"], lc["status"], lc["load"]))
    print(f"{'engine':<26}{'run s':>9}{'us/step':>10}{'x real time':>13}{'stepping us':>13}"
          "  status")
    for name, wall, steps, status, load in rows:
        sim = steps * sc.step_size
        extra = f" (+{load:.2f} s loading)" if load is not None else ""
        loop = f"{ours[name]['loop'] / max(steps, 1) * 1e6:13.0f}" if name in ours else " " * 13
        print(f"{name:<26}{wall:9.2f}{wall / max(steps, 1) * 1e6:10.0f}"
              f"{sim / wall:13.2f}{loop}  {status} at {sim:g} s{extra}")
    per = {n: w / max(s, 1) for n, w, s, _, _ in rows}
    c, i = per["our master, cosim (fmpy)"], per["our master, inprocess"]
    text = (f"ratios per step (best of {max(best_of, 1)}): cosim / inprocess = {c / i:.2f}, "
            f"cosim / cosim with the lane off = {c / per['cosim, lane off']:.2f}, "
            f"cosim / cosim with the kernel off = {c / per['cosim, kernel off']:.2f}, "
            f"inprocess / inprocess with the twins off = {i / per['inprocess, twins off']:.2f}")
    if lc is not None:
        lcs = per["libcosim (libcosimpy)"]
        text += f", cosim / libcosim = {c / lcs:.2f}, libcosim / inprocess = {lcs / i:.2f}"
    print(text)
    print(f"stepping alone (without the initialization and the termination): cosim / inprocess"
          f" = {cos['loop'] / inp['loop']:.2f}")
    print(f"real-time factor of cosim: {cos['real_time_factor']:.2f} (simulated s per wall s)")
    if lc is not None and lc["error"]:
        print(f"libcosim did not finish: {lc['error']}")
        print(f"  libcosim extrapolated to {sc.end:g} s at its measured per-step cost: "
              f"{per['libcosim (libcosimpy)'] * sc.n_steps:.2f} s")
    return per


def multirate_copy(scenario: Path, sc, sizes: dict, work: Path) -> Path:
    """The scenario on a copy of its system with per-component step sizes ``sizes``."""
    ssd = write_system(sc.system.ssd_path, work / "mr-system", sizes)
    data = json.loads(scenario.read_text())
    data["system"] = str(ssd.parent)
    path = work / f"{scenario.stem}_multirate.json"
    path.write_text(json.dumps(data))
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default=str(DEFAULT))
    ap.add_argument("--fmu-dir", help="built FMUs (default: build them into a temporary folder)")
    ap.add_argument("--profile-seconds", type=float, default=4.0, help="0: no profile")
    ap.add_argument("--end", type=float, default=None, help="flight length, s (default: the "
                    "scenario's)")
    ap.add_argument("--baseline", default=None, metavar="REF",
                    help="also compare whole runs against this commit (e.g. main)")
    ap.add_argument("--repeat", type=int, default=2, help="runs per tree with --baseline (2)")
    ap.add_argument("--skip-libcosim", action="store_true", help="no libcosim run")
    ap.add_argument("--whole-only", action="store_true",
                    help="only the whole runs (and --baseline's comparison): no engine table, "
                    "no multi-rate copy, no profile")
    ap.add_argument("--engine-repeat", type=int, default=2, metavar="N",
                    help="alternating runs of each of our master's engines, fastest kept (2)")
    ap.add_argument("--step-size", action="append", default=[], metavar="NAME=S",
                    type=step_size_argument, help="also run a multi-rate copy: NAME steps every S "
                    "seconds (repeatable), e.g. trajectory=0.01")
    args = ap.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="quadfdi-bench-"))
    scenario = cut(Path(args.scenario).resolve(), args.end, work)
    sc = load_scenario(scenario)
    try:
        fmu_dir = Path(args.fmu_dir) if args.fmu_dir else work / "fmus"
        if not args.fmu_dir:
            build_fmus(fmu_dir)
        system = assemble_system(fmu_dir, dest=work / "system", ssd=sc.system.ssd_path)
        print(f"scenario: {scenario.name} ({sc.description}), {sc.n_steps} steps of "
              f"{sc.step_size * 1e3:g} ms = {sc.end:g} s; every output recorded at every step; "
              f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} before the runs")
        if not args.whole_only:
            per = engine_rows(scenario, sc, fmu_dir, system, work / "single",
                              args.skip_libcosim, args.engine_repeat)
        if args.step_size and not args.whole_only:
            sizes = dict(args.step_size)
            mr_scenario = multirate_copy(scenario, sc, sizes, work)
            mr_system = assemble_system(fmu_dir, dest=work / "mr-lc",
                                        ssd=load_scenario(mr_scenario).system.ssd_path)
            print("multi-rate copy: " + ", ".join(f"{n} every {v * 1e3:g} ms"
                                                  for n, v in sizes.items()))
            mr = engine_rows(mr_scenario, sc, fmu_dir, mr_system, work / "multi",
                             args.skip_libcosim, args.engine_repeat)
            print("multi-rate / single-rate wall time per step: " + ", ".join(
                f"{n} {mr[n] / per[n]:.2f}" for n in per))
        whole = {f"{e} (this tree)": whole_run(None, scenario, e, fmu_dir, work / f"w-{e}")
                 for e in ("inprocess", "cosim")}
        print_whole(whole)
        if args.profile_seconds > 0 and not args.whole_only:
            print(profile_cosim(scenario, args.profile_seconds, fmu_dir, work), end="")
        if args.baseline:
            compare(args.baseline, args.repeat, scenario, fmu_dir, work)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


def compare(ref: str, repeat: int, scenario: Path, fmu_dir: Path, work: Path) -> None:
    """Whole runs of commit ``ref`` and of this tree, alternating, per engine: the best of
    ``repeat`` of each, before / after per phase."""
    tree = baseline.export(ref, work / "baseline")
    base_fmus = baseline.fmus(tree, work / "baseline-fmus")
    print(f"before = {ref} ({_describe(ref)}), after = this tree; best of {repeat} "
          "alternating runs each, child processes")
    for engine in ("inprocess", "cosim"):
        runs: dict[str, list] = {"before": [], "after": []}
        for k in range(repeat):
            runs["before"].append(whole_run(tree, scenario, engine, base_fmus,
                                            work / f"b-{engine}-{k}"))
            runs["after"].append(whole_run(None, scenario, engine, fmu_dir,
                                           work / f"a-{engine}-{k}"))
        best = {w: {p: min(r[p] for r in rs) for p in _PHASES} for w, rs in runs.items()}
        print_whole({f"{engine} before": best["before"], f"{engine} after": best["after"]})
        print(f"{engine} after / before: " + ", ".join(
            f"{p} {best['after'][p] / best['before'][p]:.2f}" for p in _PHASES
            if best["before"][p] > 0))
        for w, rs in runs.items():  # the target's measure, run by run
            ratios = sorted(r["process"] / r["stepping"] for r in rs)
            print(f"{engine} {w}: process / stepping per run, median "
                  f"{statistics.median(ratios):.3f} ({ratios[0]:.3f}-{ratios[-1]:.3f})")


def _describe(ref: str) -> str:
    import subprocess

    return subprocess.run(["git", "-C", str(ROOT), "log", "-1", "--format=%h %s", ref],
                          capture_output=True, text=True).stdout.strip()[:70]


if __name__ == "__main__":
    sys.exit(main())
