"""SSP archives and bad system input: ``pack_ssp`` writes a reproducible archive that loads back;
``open_ssp`` refuses entries that would escape its folder; every case of the bad-input corpus
``tests/data/bad_ssp`` is one InputFileError naming the file, the field and what is allowed, and
through ``quadfdi run`` exit code 2 with one line on stderr."""
from __future__ import annotations

import gc
import io
import json
import stat
import zipfile
from pathlib import Path

import pytest
from lxml import etree

from mocks import DATA
from quadfdi.components import component_class
from quadfdi.orchestrator.cli import main
from quadfdi.orchestrator.run import build_master
from quadfdi.orchestrator.errors import InputFileError
from quadfdi.orchestrator.scenario import DEFAULT_SYSTEM, load_scenario
from quadfdi.orchestrator.system.ssd import load_ssd
from quadfdi.components import component_names, parameter_set_file
from quadfdi.orchestrator.system.archive import open_ssp
from quadfdi.orchestrator.system.pack import pack_ssp

BAD = DATA / "bad_ssp"
NAMES = component_names()

# case -> (file the message names, a piece of the field, a piece of the value or None)
EXPECTED = {
    "missing_ssd": ("missing_ssd", "(folder)", "missing_ssd"),
    "malformed_ssd": ("malformed_ssd/SystemStructure.ssd", "(syntax)", "line 26"),
    "ssd_doctype": ("ssd_doctype/SystemStructure.ssd", "DOCTYPE", "DOCTYPE"),
    "unknown_source": ("unknown_source/SystemStructure.ssd", "Component[wind].source",
                       "propeller.fmu"),
    "unknown_connector": ("unknown_connector/SystemStructure.ssd", "endConnector",
                          "plant.wind_forse[1]"),
    "connector_not_in_class": ("connector_not_in_class/SystemStructure.ssd",
                               "Component[plant].Connector[altitude]", None),
    "type_mismatch": ("type_mismatch/SystemStructure.ssd", "Connection", "(Integer)"),
    "unit_mismatch": ("unit_mismatch/SystemStructure.ssd", "Connection", "[N]"),
    "ssv_missing": ("ssv_missing/SystemStructure.ssd", "Component[plant].ParameterBinding",
                    "airframe.ssv"),
    "ssv_outside_folder": ("ssv_outside_folder/SystemStructure.ssd", "ParameterBinding",
                           "../missing_ssd/airframe.ssv"),
    "ssv_unknown_parameter": ("ssv_unknown_parameter/airframe.ssv", "Parameter[m_bdy]", "m_bdy"),
    "ssv_out_of_range": ("ssv_out_of_range/airframe.ssv", "Parameter[m_body]", "-0.68"),
    "ssv_wrong_type": ("ssv_wrong_type/airframe.ssv", "Parameter[n_substeps]", "ssv:Real"),
    "ssv_not_a_number": ("ssv_not_a_number/airframe.ssv", "Parameter[m_body]", "heavy"),
    "ssv_unit_mismatch": ("ssv_unit_mismatch/airframe.ssv", "Parameter[m_body]", "g"),
    "ssv_malformed": ("ssv_malformed/airframe.ssv", "(syntax)", "line 9"),
    "ssv_doctype": ("ssv_doctype/airframe.ssv", "DOCTYPE", "DOCTYPE"),
    "parent_entry.ssp": ("parent_entry.ssp", "entry['../evil']", "../evil"),
    "absolute_entry.ssp": ("absolute_entry.ssp", "entry['/tmp/quadfdi-evil']",
                           "/tmp/quadfdi-evil"),
    "symlink_entry.ssp": ("symlink_entry.ssp", "entry['airframe.ssv']", "symbolic link"),
    "not_a_zip.ssp": ("not_a_zip.ssp", "(archive)", "not_a_zip.ssp"),
    "no_ssd.ssp": ("no_ssd.ssp", "(archive)", "no_ssd.ssp"),
    "bad_ssv_in_archive.ssp": ("bad_ssv_in_archive.ssp!/airframe.ssv", "Parameter[m_body]",
                               "-0.68"),
}
CASES = sorted(p.name for p in BAD.iterdir())


def _stored(z: zipfile.ZipFile, name: str, data: bytes, mode: int = stat.S_IFREG | 0o644):
    info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
    info.create_system = 3
    info.external_attr = mode << 16
    z.writestr(info, data)


def corpus_archives() -> dict[str, bytes]:
    """The corpus's .ssp files, rebuilt from its folders (a valid SSD and .ssv each, plus the
    defect); stored uncompressed so the bytes do not depend on the zlib version."""
    ssd = (BAD / "ssv_unknown_parameter" / "SystemStructure.ssd").read_bytes()  # unmodified SSD
    ssv = (BAD / "unknown_source" / "airframe.ssv").read_bytes()  # unmodified .ssv
    negative = (BAD / "ssv_out_of_range" / "airframe.ssv").read_bytes()
    defects = {
        "parent_entry.ssp": lambda z: _stored(z, "../evil", b"outside"),
        "absolute_entry.ssp": lambda z: _stored(z, "/tmp/quadfdi-evil", b"outside"),
        "symlink_entry.ssp": None,
        "no_ssd.ssp": None,
        "bad_ssv_in_archive.ssp": None,
    }
    out: dict[str, bytes] = {"not_a_zip.ssp": b"This is a text file, not a zip archive.\n"}
    for name, defect in defects.items():
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
            if name != "no_ssd.ssp":
                _stored(z, "SystemStructure.ssd", ssd)
            if name == "symlink_entry.ssp":
                _stored(z, "airframe.ssv", b"/etc/passwd", stat.S_IFLNK | 0o777)
            else:
                _stored(z, "airframe.ssv", negative if name == "bad_ssv_in_archive.ssp" else ssv)
            if defect:
                defect(z)
        out[name] = buf.getvalue()
    return out


def test_every_corpus_case_has_an_expectation_and_archives_are_reproducible():
    assert set(CASES) == set(EXPECTED)
    for name, data in corpus_archives().items():
        assert (BAD / name).read_bytes() == data, name


def _scenario(tmp_path: Path, system: Path, **extra) -> Path:
    path = tmp_path / "scenario.json"
    path.write_text(json.dumps({"system": str(system), "end": 0.01, "stepSize": 0.001, **extra}))
    return path


@pytest.mark.parametrize("case", CASES)
def test_bad_system_is_one_input_file_error(tmp_path, case):
    file, field, value = EXPECTED[case]
    if case == "missing_ssd":  # the scenario refuses it first; the loader names the folder
        with pytest.raises(InputFileError) as e:
            load_ssd(BAD / case)
    else:
        with pytest.raises(InputFileError) as e:
            build_master(load_scenario(_scenario(tmp_path, BAD / case)))
    err = e.value
    assert err.file.endswith(file), err.file
    assert field in err.field, err.field
    if value is not None:
        assert value in str(err.value), err.value
    assert err.allowed and "\n" not in str(err)


@pytest.mark.parametrize("case", CASES)
def test_bad_system_through_cli_exits_2_with_one_line(tmp_path, capsys, case):
    out = tmp_path / "out"
    assert main(["run", str(_scenario(tmp_path, BAD / case)), "--out", str(out), "--quiet"]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert "Traceback" not in captured.err and "is not allowed:" in lines[0]
    assert case in lines[0] and lines[0].startswith("quadfdi run: error: ")
    assert not out.exists()  # nothing ran
    assert not Path("/tmp/quadfdi-evil").exists()


def test_corpus_base_is_valid(tmp_path):
    """The corpus's unmodified SSD and .ssv load and run: each case fails for its defect only."""
    (tmp_path / "SystemStructure.ssd").write_bytes(
        (BAD / "ssv_unknown_parameter" / "SystemStructure.ssd").read_bytes())
    (tmp_path / "airframe.ssv").write_bytes((BAD / "unknown_source" / "airframe.ssv").read_bytes())
    sc = load_scenario(_scenario(tmp_path, tmp_path))
    assert sc.bound["plant"] == {"m_body": 0.68, "n_substeps": 1}
    assert build_master(sc).run(sc.n_steps, sc.events, []).steps == 10


def _fake_fmus(tmp_path: Path, names=NAMES) -> Path:
    d = tmp_path / "fmus"
    d.mkdir()
    for n in names:
        (d / f"{n}.fmu").write_bytes(f"not really an FMU: {n}".encode())
    return d


def test_pack_writes_ssd_sets_and_fmus_reproducibly(tmp_path):
    fmus = _fake_fmus(tmp_path)
    a = pack_ssp(DEFAULT_SYSTEM, fmus, tmp_path / "a.ssp")
    b = pack_ssp(DEFAULT_SYSTEM, fmus, tmp_path / "b.ssp")
    assert a.read_bytes() == b.read_bytes()
    with zipfile.ZipFile(a) as z:
        names = z.namelist()
        assert names == (["SystemStructure.ssd"] + [parameter_set_file(n) for n in NAMES]
                         + [f"resources/{n}.fmu" for n in NAMES])
        ssd = (DEFAULT_SYSTEM / "SystemStructure.ssd").read_bytes()
        assert z.read("SystemStructure.ssd") == ssd
        assert z.read("detector_mocap.ssv") == (DEFAULT_SYSTEM / "detector_mocap.ssv").read_bytes()
        assert z.read("resources/wind.fmu") == b"not really an FMU: wind"
        assert {i.date_time for i in z.infolist()} == {(1980, 1, 1, 0, 0, 0)}
    assert not list(tmp_path.glob(".*partial"))


def test_packed_archive_validates_and_loads_with_the_same_parameters(tmp_path):
    import fmpy

    schemas = Path(fmpy.__file__).parent / "ssp" / "schema"
    ssd_schema = etree.XMLSchema(etree.parse(str(schemas / "SystemStructureDescription.xsd")))
    ssv_schema = etree.XMLSchema(etree.parse(str(schemas / "SystemStructureParameterValues.xsd")))
    ssp = pack_ssp(DEFAULT_SYSTEM, _fake_fmus(tmp_path), tmp_path / "q.ssp")
    with zipfile.ZipFile(ssp) as z:
        assert ssd_schema.validate(etree.fromstring(z.read("SystemStructure.ssd")))
        for n in NAMES:
            assert ssv_schema.validate(etree.fromstring(z.read(parameter_set_file(n)))), n

    system = load_ssd(ssp)
    assert system.file == ssp and system.archive == ssp
    root = system.root
    assert (root / "resources" / "detector.fmu").is_file()
    assert system.element("plant").bindings[0].parameter_set.file == f"{ssp}!/airframe.ssv"
    assert system.experiment.step_size == 0.001
    del system
    gc.collect()
    assert not root.exists()  # the extracted folder goes with the model

    sc = load_scenario(_scenario(tmp_path, ssp, end=0.1))
    for n in NAMES:
        assert sc.params[n] == component_class(n).default_params(), n


def test_missing_fmu_is_an_error_unless_allowed(tmp_path, capsys):
    fmus = _fake_fmus(tmp_path, ("plant", "sensors", "controller", "trajectory", "wind"))
    with pytest.raises(InputFileError) as e:
        pack_ssp(DEFAULT_SYSTEM, fmus, tmp_path / "q.ssp")
    assert e.value.file == str(fmus / "detector.fmu")
    assert e.value.field == "Component[detector].source" and "make fmus" in e.value.allowed
    assert not (tmp_path / "q.ssp").exists()

    out = pack_ssp(DEFAULT_SYSTEM, fmus, tmp_path / "q.ssp", allow_missing_fmus=True)
    with zipfile.ZipFile(out) as z:
        assert "resources/detector.fmu" not in z.namelist()
        assert "resources/plant.fmu" in z.namelist() and "detector_mocap.ssv" in z.namelist()

    args = ["ssp", "--ssd-dir", str(DEFAULT_SYSTEM), "--fmu-dir", str(fmus), "--out",
            str(tmp_path / "cli.ssp")]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "detector.fmu" in err[0]
    assert main(args + ["--allow-missing-fmus"]) == 0
    assert capsys.readouterr().out.strip() == str(tmp_path / "cli.ssp")


def _zip(path: Path, entries) -> Path:
    with zipfile.ZipFile(path, "w") as z:
        for name, data, *mode in entries:
            _stored(z, name, data, *mode)
    return path


@pytest.mark.parametrize("entries,field,allowed", [
    ([("a/../../evil", b"x")], "entry['a/../../evil']", "no '..'"),
    ([("/etc/evil", b"x")], "entry['/etc/evil']", "no absolute path"),
    ([("C:/evil", b"x")], "entry['C:/evil']", "no absolute path"),
    ([("dir\\evil", b"x")], "entry['dir\\\\evil']", "forward slashes"),
    ([("link", b"/etc", stat.S_IFLNK | 0o777)], "entry['link']", "no symlinks"),
    ([("fifo", b"", stat.S_IFIFO | 0o644)], "entry['fifo']", "regular files and folders"),
    ([("a", b"1"), ("./a", b"2")], "entry['./a']", "each entry once"),
], ids=["parent", "absolute", "drive", "backslash", "symlink", "fifo", "duplicate"])
def test_open_ssp_refuses_unsafe_entries_and_writes_nothing(tmp_path, entries, field, allowed):
    archive = _zip(tmp_path / "bad.ssp", [("ok.txt", b"fine")] + entries)
    dest = tmp_path / "dest"
    with pytest.raises(InputFileError) as e:
        open_ssp(archive, dest)
    assert e.value.file == str(archive) and e.value.field == field
    assert allowed in e.value.allowed
    assert not dest.exists()


def test_open_ssp_limits_size_and_entries(tmp_path):
    archive = _zip(tmp_path / "big.ssp", [("a", b"x" * 600), ("b", b"y" * 600)])
    with pytest.raises(InputFileError, match="at most 1000 bytes"):
        open_ssp(archive, tmp_path / "d1", max_bytes=1000)
    with pytest.raises(InputFileError, match="at most 1 entries"):
        open_ssp(archive, tmp_path / "d2", max_entries=1)
    folder = open_ssp(archive, tmp_path / "d3")
    assert sorted(p.name for p in folder.iterdir()) == ["a", "b"]
    assert (folder / "a").read_bytes() == b"x" * 600


def test_open_ssp_counts_bytes_while_extracting(tmp_path):
    """A header that understates the size does not get past the limit."""
    archive = _zip(tmp_path / "liar.ssp", [("a", b"x" * 5000)])
    data = bytearray(archive.read_bytes())
    # patch the central directory's uncompressed size (4 bytes at offset 24 of the record)
    cd = data.rindex(b"PK\x01\x02")
    data[cd + 24:cd + 28] = (10).to_bytes(4, "little")
    archive.write_bytes(bytes(data))
    with pytest.raises(InputFileError):
        open_ssp(archive, tmp_path / "d", max_bytes=100)
