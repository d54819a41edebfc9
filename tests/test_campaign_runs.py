"""Running a campaign: 1 vs 2 local workers give the same table, a finished folder reruns
nothing, a worker that dies has its case rerun, a failing case becomes a row, a Dask cluster
gives the same table as the local pool, an unreachable scheduler is an input error."""
from __future__ import annotations

import functools
import json

import pytest

from quadfdi.orchestrator.campaign import SUMMARY_COLUMNS, read_table, run_campaign, summary_row
from quadfdi.orchestrator.cli import main

from campaign_helpers import Cluster, die_once, free_port, spec_file, table_rows


@pytest.fixture(scope="module")
def local_runs(tmp_path_factory):
    """The test spec on 1 and on 2 local workers."""
    d = tmp_path_factory.mktemp("campaign")
    spec = spec_file(d)
    one = run_campaign(spec, d / "one", workers=1, quiet=True)
    two = run_campaign(spec, d / "two", workers=2, quiet=True)
    return spec, one, two


@pytest.mark.slow
def test_one_and_two_workers_give_the_same_table(local_runs):
    spec, one, two = local_runs
    assert table_rows(one.rows) == table_rows(two.rows)
    assert [r["case"] for r in one.rows] == [f"c{i:04d}" for i in range(6)]
    by = {r["case"]: r for r in one.rows}
    assert all(r["status"] == "completed" for r in one.rows)
    # total losses are detected on the right rotor within 50 ms; 50 % is not isolated
    for cid, rotor in (("c0001", 1), ("c0003", 2)):
        assert by[cid]["detected"] == 1 and by[cid]["detection_rotor"] == rotor
        assert 0 < by[cid]["detection_delay"] < 0.05 and by[cid]["isolation_correct"] == 1
        assert by[cid]["tracking_max_after_fault"] > 0.1 and by[cid]["false_alarm_time"] == 0
    assert by["c0000"]["detected"] == 0 and by["c0000"]["detection_delay"] is None
    # the sharp 2 N gusts raise alarms in the fault-free flights
    assert by["c0004"]["detected"] is None and by["c0004"]["false_alarm_time"] > 0
    # the files: the table as CSV and Parquet, each case's scenario, the report
    out = one.out
    assert table_rows(read_table(out / "results.csv")) == table_rows(one.rows)
    import pyarrow.parquet as pq

    pt = pq.read_table(out / "results.parquet").to_pylist()
    assert [r["case"] for r in pt] == [r["case"] for r in one.rows]
    assert pt[1]["detection_delay"] == by["c0001"]["detection_delay"]
    assert sorted(p.name for p in (out / "cases").iterdir()) == \
        [f"c{i:04d}.json" for i in range(6)]
    names = {p.name for p in out.iterdir()}
    assert {"detection_delay.png", "detection_rate.png", "false_alarms.png",
            "tracking_after_fault.png", "summary.txt", "progress.jsonl"} <= names
    assert "faulty flights 4: detected 2 (50 %)" in (out / "summary.txt").read_text()
    # a case file reruns on its own to the same summary
    from quadfdi.orchestrator.run import run_scenario

    again = summary_row(run_scenario(out / "cases" / "c0003.json", quiet=True, plots=False))
    assert {k: v for k, v in again.items() if k != "wall_time"} == \
        {k: by["c0003"][k] for k in SUMMARY_COLUMNS if k != "wall_time"}


@pytest.mark.slow
def test_same_spec_in_a_finished_folder_reruns_nothing(local_runs):
    spec, one, _ = local_runs
    # a folder written before campaign.json recorded its spec's digest is taken as it is
    info = json.loads((one.out / "campaign.json").read_text())
    digest = info.pop("spec_digest")
    (one.out / "campaign.json").write_text(json.dumps(info))
    again = run_campaign(spec, one.out, workers=1, quiet=True, report=False)
    assert again.ran == 0 and again.skipped == 6 and again.pending == 0
    assert again.rows == one.rows  # wall times too: the rows are the recorded ones
    assert json.loads((one.out / "campaign.json").read_text())["spec_digest"] == digest


def fail_case(target: str, task: dict) -> None:
    if task["case"] == target:
        raise RuntimeError("boom in a test hook")


def _chain(task, fns=()):
    for f in fns:
        f(task)


@pytest.mark.slow
def test_dying_worker_and_failing_case(tmp_path, local_runs):
    _, one, _ = local_runs
    flag = tmp_path / "died"
    hook = functools.partial(_chain, fns=(functools.partial(die_once, "c0001", str(flag)),
                                          functools.partial(fail_case, "c0005")))
    res = run_campaign(spec_file(tmp_path), tmp_path / "out", workers=2, quiet=True,
                       case_hook=hook)
    assert flag.exists()  # the worker did die
    assert [r["case"] for r in res.rows] == [f"c{i:04d}" for i in range(6)]
    by = {r["case"]: r for r in res.rows}
    assert by["c0005"]["status"] == "failed"
    assert by["c0005"]["error"] == "RuntimeError: boom in a test hook"
    good = [r for r in table_rows(res.rows) if r["case"] != "c0005"]
    assert good == [r for r in table_rows(one.rows) if r["case"] != "c0005"]
    progress = [json.loads(x) for x in (tmp_path / "out" / "progress.jsonl").read_text()
                .splitlines()]
    assert sorted(p["case"] for p in progress) == [f"c{i:04d}" for i in range(6)]
    assert {p["case"]: p["attempts"] for p in progress}["c0001"] == 2
    # the CLI's exit code for a campaign with a failed case is 1 (rerun: nothing runs again)
    assert main(["sweep", str(spec_file(tmp_path)), "--out", str(tmp_path / "out"),
                 "--quiet", "--workers", "1"]) == 1


# ------------------------------------------------------------------------------------- Dask

@pytest.fixture
def dask_cluster(tmp_path):
    """A Dask scheduler and two single-threaded workers on 127.0.0.1, stopped afterwards."""
    cluster = Cluster(tmp_path, "c")
    try:
        yield cluster.address
    finally:
        cluster.stop()


@pytest.mark.slow
@pytest.mark.integration
def test_dask_cluster_gives_the_same_table(tmp_path, local_runs, dask_cluster):
    _, one, _ = local_runs
    res = run_campaign(spec_file(tmp_path), tmp_path / "out", scheduler=dask_cluster, quiet=True)
    assert table_rows(res.rows) == table_rows(one.rows)
    pids = {json.loads(x)["pid"] for x in (tmp_path / "out" / "progress.jsonl").read_text()
            .splitlines()}
    assert len(pids) == 2  # both workers took cases


def test_unreachable_scheduler_is_an_input_error(tmp_path, capsys):
    port = free_port()  # nothing listens there
    spec = spec_file(tmp_path)
    code = main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--quiet",
                 "--scheduler", f"tcp://127.0.0.1:{port}"])
    assert code == 2
    err = capsys.readouterr().err
    assert "cannot connect to the Dask scheduler" in err and "Traceback" not in err
