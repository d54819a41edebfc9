"""Any file the command line reads (scenario, sweep spec, SSD, SSV), with any structure, size or
encoding: one line naming the file, exit 2, never a traceback.

The files are made here (a 17 MiB one is no corpus material): nesting thousands of levels deep
(Python's JSON and YAML readers raise RecursionError), past the size limits, UTF-16, Latin-1, NUL
bytes, random bytes, empty, and a folder where a file should be.
"""
from __future__ import annotations

import random
import shutil

import pytest

from quadfdi.orchestrator.cli import main
from quadfdi.orchestrator.paths import SYSTEM_DIR

DEEP = 5000


def _texts(kind: str) -> dict[str, bytes]:
    """Pathological contents for a file of ``kind`` ('json', 'yaml' or 'xml')."""
    rng = random.Random(7)
    common = {
        "utf16": '{"end": 1.0}'.encode("utf-16"),
        "latin1": '{"description": "café"}'.encode("latin-1"),
        "nul": b'{"end": \x00 1.0}',
        "random": bytes(rng.randrange(256) for _ in range(4096)),
        "empty": b"",
    }
    if kind == "json":
        deep = ('{"a": ' * DEEP + "1" + "}" * DEEP).encode()
        wide = ('{"events": ' + "[" * 80 + "]" * 80 + "}").encode()
        big = b'{"description": "' + b"x" * (17 * 2**20) + b'"}'
        return {**common, "deep": deep, "deep_but_readable": wide, "big": big}
    if kind == "yaml":
        return {**common, "deep": ("a: " + "[" * DEEP + "]" * DEEP + "\n").encode(),
                "alias_bomb": b"a: &a [x, x]\nb: &b [*a, *a]\nc: &c [*b, *b]\nd: [*c, *c]\n"}
    return {**common, "deep": ('<?xml version="1.0"?>' + "<a>" * DEEP + "</a>" * DEEP).encode(),
            "big": b'<?xml version="1.0"?><a>' + b" " * (65 * 2**20) + b"</a>"}


def _check(argv, capsys, path):
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err and str(path) in err


@pytest.mark.parametrize("case", sorted(_texts("json")))
def test_a_bad_json_scenario_is_one_line(tmp_path, capsys, case):
    path = tmp_path / f"{case}.json"
    path.write_bytes(_texts("json")[case])
    _check(["check", str(path)], capsys, path)


@pytest.mark.parametrize("case", sorted(_texts("yaml")))
def test_a_bad_yaml_scenario_is_one_line(tmp_path, capsys, case):
    path = tmp_path / f"{case}.yaml"
    path.write_bytes(_texts("yaml")[case])
    _check(["run", str(path), "--quiet", "--out", str(tmp_path / "out")], capsys, path)


@pytest.mark.parametrize("case", ["deep", "utf16", "random", "empty"])
def test_a_bad_sweep_spec_is_one_line(tmp_path, capsys, case):
    path = tmp_path / f"{case}.json"
    path.write_bytes(_texts("json")[case])
    _check(["sweep", str(path), "--out", str(tmp_path / "out"), "--quiet"], capsys, path)


def _system_with(tmp_path, name: str, data: bytes):
    """A copy of the project's system whose file ``name`` holds ``data``, and a scenario on it."""
    system = tmp_path / "system"
    shutil.copytree(SYSTEM_DIR, system, ignore=shutil.ignore_patterns("scenarios", "sweeps"))
    (system / name).write_bytes(data)
    scenario = tmp_path / "s.json"
    scenario.write_text('{"system": "system", "end": 0.01}')
    return scenario, system / name


@pytest.mark.parametrize("case", sorted(_texts("xml")))
@pytest.mark.parametrize("name", ["SystemStructure.ssd", "wind.ssv"])
def test_a_bad_ssd_or_ssv_is_one_line(tmp_path, capsys, case, name):
    scenario, path = _system_with(tmp_path, name, _texts("xml")[case])
    _check(["check", str(scenario)], capsys, path)


def test_a_folder_where_a_file_should_be(tmp_path, capsys):
    path = tmp_path / "folder.json"
    path.mkdir()
    _check(["check", str(path)], capsys, path)


def test_a_byte_order_mark_is_accepted(tmp_path, capsys):
    path = tmp_path / "bom.json"
    path.write_bytes(b"\xef\xbb\xbf" + f'{{"system": "{SYSTEM_DIR}", "end": 0.5}}'.encode())
    assert main(["check", str(path)]) == 0
