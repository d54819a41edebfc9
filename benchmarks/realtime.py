"""Real-time factor of the in-process closed loop at 1 ms, and where a step's time goes.

    .venv/bin/python benchmarks/realtime.py [SCENARIO]

Prints, measured side by side in this run: the wall time and real-time factor of the whole
scenario (in-process engine), the cost of one step of each component alone, and their share of
a master step (the rest is the master: event handling, wiring, recording, observers).
"""
import sys
import time
from pathlib import Path

from quadfdi.components import component_class
from quadfdi.orchestrator.run import run_scenario

ROOT = Path(__file__).resolve().parents[1]


def component_costs(n=4000, dt=1e-3):
    costs = {}
    for name in ("plant", "controller", "detector", "trajectory", "wind"):
        c = component_class(name)()
        if name == "plant":
            c.u[0:4] = [c.params.hover_thrust] * 4
        c.reset()
        t0 = time.perf_counter()
        for k in range(n):
            c.step(k * dt, dt)
        costs[name] = (time.perf_counter() - t0) / n
    return costs


def main(argv):
    scenario = argv[1] if len(argv) > 1 else str(ROOT / "ssp/scenarios/square_rotor2_loss.json")
    s = run_scenario(scenario, engine="inprocess", quiet=True, plots=False)
    per_step = s["wall_time"] / s["steps"]
    costs = component_costs()
    print(f"scenario: {Path(scenario).name}, {s['steps']} steps of {s['step_size'] * 1e3:g} ms")
    print(f"in-process: wall {s['wall_time']:.2f} s, real-time factor {s['real_time_factor']:.2f}"
          f" ({per_step * 1e6:.0f} us per step)")
    total = sum(costs.values())
    for name, c in costs.items():
        print(f"  {name:<10} {c * 1e6:7.1f} us/step  {c / per_step:6.1%} of a master step")
    print(f"  {'master':<10} {(per_step - total) * 1e6:7.1f} us/step  "
          f"{(per_step - total) / per_step:6.1%} (wiring, events, recording)")
    print(f"ratio components / master step: {total / per_step:.2f}")


if __name__ == "__main__":
    main(sys.argv)
