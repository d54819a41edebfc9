"""Cost of the master itself: per step and per connection, with do-nothing components.

    .venv/bin/python benchmarks/bench_master.py

Five components of 20 inputs and 20 outputs whose ``step`` does nothing; the master runs 20 000
steps with 0 and with 50 connections (the closed loop has 50) and with observers as ``quadfdi
run`` uses them. Prints microseconds per step and per connection.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

from quadfdi.components.interface import Component, vector
from quadfdi.orchestrator.master import Master
from quadfdi.orchestrator.observers import Recorder, Summary
from quadfdi.orchestrator.slaves import InProcessSlave

N_STEPS = 20_000


@dataclass(frozen=True)
class _P:
    pass


class Null(Component):
    INPUTS = vector("u", 20, "1", "")
    OUTPUTS = vector("y", 20, "1", "")

    @classmethod
    def default_params(cls):
        return _P()

    def reset(self):
        pass

    def step(self, t, dt):
        pass


def bench(n_conn: int, observers=()) -> float:
    slaves = [InProcessSlave(f"s{i}", Null) for i in range(5)]
    # slave i feeds slave i + 1: five (source, destination) pairs, as in the closed loop's seven
    conns = [(f"s{c % 5}", f"y[{c // 5 + 1}]", f"s{(c + 1) % 5}", f"u[{c // 5 + 1}]")
             for c in range(n_conn)]
    master = Master(slaves, conns, 0.001)
    t = time.perf_counter()
    result = master.run(N_STEPS, (), list(observers))
    assert result.status == "completed"
    return (time.perf_counter() - t) / N_STEPS * 1e6, len(conns)


def main() -> None:
    base, _ = bench(0)
    full, n = bench(50)
    obs, _ = bench(50, [Recorder(), Summary()])
    print(f"5 null slaves, no connections: {base:6.2f} us/step")
    print(f"with {n} connections:           {full:6.2f} us/step "
          f"({(full - base) / n:.3f} us per connection)")
    print(f"plus recorder and summary:     {obs:6.2f} us/step")


if __name__ == "__main__":
    main()
