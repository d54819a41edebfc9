"""The paper's cases under ``--engine cosim`` (FMU slaves) give the same time series as
``inprocess`` (component objects): every recorded variable at every step, to 1e-9."""
import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from quadfdi.orchestrator.paper_cases import CASES, SCENARIOS
from quadfdi.orchestrator.run import run_scenario

pytestmark = [pytest.mark.slow, pytest.mark.integration]


def _both(args):
    scenario, fmu_dir, out = args
    series = []
    for engine in ("inprocess", "cosim"):
        d = f"{out}/{engine}"
        s = run_scenario(scenario, engine=engine, out=d, quiet=True, plots=False,
                         fmu_dir=fmu_dir)
        series.append((s["status"], np.genfromtxt(f"{d}/results.csv", delimiter=",",
                                                  names=True)))
    return series


@pytest.fixture(scope="module")
def results(fmu_dir, tmp_path_factory):
    jobs = [(str(SCENARIOS / f), str(fmu_dir), str(tmp_path_factory.mktemp(f.split(".")[0])))
            for _, f in CASES]
    # fresh interpreters: a forked worker would inherit FMU modules this process loaded from
    # another build (pythonfmu imports an FMU's module by name, the first one loaded wins)
    with ProcessPoolExecutor(max_workers=2, mp_context=multiprocessing.get_context("spawn")) as pool:
        return dict(zip([n for n, _ in CASES], pool.map(_both, jobs)))


@pytest.mark.parametrize("case", [n for n, _ in CASES])
def test_cosim_equals_inprocess(results, case):
    (st_a, a), (st_b, b) = results[case]
    assert st_a == st_b == "completed"
    assert a.dtype.names == b.dtype.names and a.shape == b.shape
    worst = max(float(np.max(np.abs(a[n] - b[n]))) for n in a.dtype.names)
    assert worst <= 1e-9
