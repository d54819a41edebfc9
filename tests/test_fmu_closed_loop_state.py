"""The closed loop of FMUs: save every FMU's state at 10 s, run to 20 s; restore, run to 20 s
again: bit-identical outputs; the same through serialize/deserialize (issue: FMUs)."""
from pathlib import Path

import pytest

from quadfdi.orchestrator.slaves.fmu import FmuSlave
from quadfdi.orchestrator.scenario import DEFAULT_SYSTEM
from quadfdi.orchestrator.system.ssd import load_ssd

pytestmark = [pytest.mark.slow, pytest.mark.integration]
DT = 1e-3


class Loop:
    """A plain Jacobi loop over FmuSlaves wired by the project's SSD."""

    def __init__(self, fmu_dir: Path):
        system = load_ssd(DEFAULT_SYSTEM)
        self.slaves = [FmuSlave(e.name, fmu_dir / f"{e.stem}.fmu") for e in system.elements]
        by_name = {s.name: n for n, s in enumerate(self.slaves)}
        self.links = [(by_name[c.start_element], self.slaves[by_name[c.start_element]]
                       .output_names.index(c.start_connector), by_name[c.end_element],
                       self.slaves[by_name[c.end_element]].input_names.index(c.end_connector))
                      for c in system.connections]
        self.plant = by_name["plant"]
        self.alpha2 = self.slaves[self.plant].input_names.index("alpha[2]")
        for s in self.slaves:
            s.setup(0.0, 20.0)
            s.enter_initialization()
        for _ in range(3):
            self.transfer()
        for s in self.slaves:
            s.exit_initialization()
        self.transfer()

    def transfer(self):
        outs = [s.get_all_outputs() for s in self.slaves]
        for src, o, dst, i in self.links:
            self.slaves[dst].set_inputs([i], [outs[src][o]])
        return outs

    def run(self, k0, k1):
        rows = []
        for k in range(k0, k1):
            if k == 11000:  # rotor 2 lost at 11 s: after the save point
                self.slaves[self.plant].set_inputs([self.alpha2], [1.0])
            for s in self.slaves:
                s.do_step(k * DT, DT)
            rows.append(self.transfer())
        return rows

    def close(self):
        for s in self.slaves:
            s.terminate()


def test_save_restore_and_serialize_are_bit_identical(fmu_dir):
    loop = Loop(fmu_dir)
    try:
        loop.run(0, 10000)
        saved = [s.save_state() for s in loop.slaves]
        blobs = [s.serialize_state(st) for s, st in zip(loop.slaves, saved)]
        first = loop.run(10000, 20000)
        for s, st in zip(loop.slaves, saved):
            s.restore_state(st)
        second = loop.run(10000, 20000)
        for s, blob in zip(loop.slaves, blobs):
            s.restore_state(s.deserialize_state(blob))
        third = loop.run(10000, 20000)
    finally:
        loop.close()
    assert first == second
    assert first == third
    # the loss at 11 s was detected in all three continuations: the state held the detector
    det = [s.name for s in loop.slaves].index("detector")
    rotor = loop.slaves[det].output_names.index("rotor")
    assert first[-1][det][rotor] == 2
