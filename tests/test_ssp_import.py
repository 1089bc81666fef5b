"""SSP import, bad input: a malformed archive, a missing FMU, an unknown variable, an entry that
points outside its folder. Each is one line naming the archive and the element, exit 2, and
nothing is written outside the unpacking folder."""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest

from armcosim import scenario
from armcosim.cli import main
from armcosim.exchange.ssp_export import write_ssp


@pytest.fixture(scope="module")
def archive(fmu_dir, tmp_path_factory):
    return write_ssp(scenario.load("fig12_proposed"), tmp_path_factory.mktemp("ssp") / "fig12.ssp", fmu_dir).path


def _rewritten(src, dest, change) -> str:
    """A copy of ``src`` with ``change(name, data) -> (name, data) | None`` applied to each entry."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w") as zout:
        for item in zin.infolist():
            if (new := change(item.filename, zin.read(item))) is not None:
                zout.writestr(new[0], new[1])
    return str(dest)


def _ssd_edit(old: bytes, new: bytes):
    def change(name, data):
        if name == "SystemStructure.ssd":
            assert old in data
            data = data.replace(old, new)
        return name, data
    return change


def _one_line_error(capsys, argv) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


def test_a_file_that_is_not_an_archive(tmp_path, capsys):
    bad = tmp_path / "broken.ssp"
    bad.write_bytes(b"PK\x03\x04 not really")
    assert "broken.ssp: not an SSP archive" in _one_line_error(capsys, ["run", str(bad), "-o", str(tmp_path)])


def test_malformed_xml_names_the_file(archive, tmp_path, capsys):
    path = _rewritten(archive, tmp_path / "x.ssp", _ssd_edit(b"</ssd:System>", b"</ssd:Sys>"))
    assert "SystemStructure.ssd is not XML" in _one_line_error(capsys, ["run", path, "-o", str(tmp_path)])


def test_a_missing_fmu_names_the_component(archive, tmp_path, capsys):
    path = _rewritten(archive, tmp_path / "x.ssp",
                      lambda name, data: None if name == "resources/ArmController.fmu" else (name, data))
    err = _one_line_error(capsys, ["run", path, "-o", str(tmp_path)])
    assert "Component 'controller'" in err and "resources/ArmController.fmu" in err


def test_an_unknown_variable_names_the_connection(archive, tmp_path, capsys):
    path = _rewritten(archive, tmp_path / "x.ssp",
                      _ssd_edit(b'endConnector="theta_meas"', b'endConnector="theta_mess"'))
    err = _one_line_error(capsys, ["run", path, "-o", str(tmp_path)])
    assert "Connection" in err and "has no variable 'theta_mess'" in err


def test_an_unknown_parameter_names_the_component(archive, tmp_path, capsys):
    path = _rewritten(archive, tmp_path / "x.ssp", _ssd_edit(b'name="coulomb"', b'name="coulomn"'))
    err = _one_line_error(capsys, ["run", path, "-o", str(tmp_path)])
    assert "Component 'plant'" in err and "'coulomn'" in err


@pytest.mark.parametrize("entry", ["../escaped.txt", "/tmp/armcosim-escaped.txt", "resources/../../escaped.txt"])
def test_an_entry_outside_the_folder_is_refused_and_nothing_is_extracted(archive, tmp_path, capsys, entry):
    target = tmp_path / "x.ssp"
    with zipfile.ZipFile(archive) as zin, zipfile.ZipFile(target, "w") as zout:
        for item in zin.infolist():
            zout.writestr(item, zin.read(item))
        zout.writestr(entry, b"outside")
    err = _one_line_error(capsys, ["run", str(target), "-o", str(tmp_path / "out")])
    assert repr(entry) in err and "refused" in err
    from armcosim.exchange.ssp_import import SspError, safe_extract

    unpack = tmp_path / "deep" / "unpack"
    with pytest.raises(SspError, match="refused"):
        safe_extract(target, unpack)
    assert not unpack.exists()  # nothing extracted at all, the good entries neither
    assert not (tmp_path / "deep" / "escaped.txt").exists() and not (tmp_path / "escaped.txt").exists()
    assert not Path("/tmp/armcosim-escaped.txt").exists()


@pytest.mark.parametrize("old, new, message", [
    (b'seed="', b'seed="x', "armcosim Export annotation seed: Integer value 'x"),
    (b'seed="', b'seed="-', "armcosim Export annotation seed: -"),
    (b'endConnector="link_in" />', b'endConnector="link_in"><ssc:LinearTransformation factor="abc"/></ssd:Connection>',
     "LinearTransformation factor: Real value 'abc' is not valid"),
    (b'endConnector="link_in" />', b'endConnector="link_in"><ssc:LinearTransformation offset="zz"/></ssd:Connection>',
     "LinearTransformation offset: Real value 'zz' is not valid"),
])
def test_a_malformed_number_in_the_ssd_names_where_it_stands(archive, tmp_path, capsys, old, new, message):
    def once(name, data):  # the first occurrence only
        if name == "SystemStructure.ssd":
            assert old in data
            data = data.replace(old, new, 1)
        return name, data

    path = _rewritten(archive, tmp_path / "x.ssp", once)
    assert message in _one_line_error(capsys, ["run", path, "-o", str(tmp_path)])


@pytest.mark.parametrize("hostile, expected", [
    ("../../escaped", "escaped"),
    ("/tmp/armcosim-absolute", "tmp_armcosim-absolute"),
    ("two&#10;lines", "two_lines"),
    ("..", "x"),
])
def test_the_systems_name_from_an_archive_becomes_a_safe_log_name_inside_o(archive, tmp_path, hostile, expected):
    """The SSD root's name named the log unchecked: '../', absolute paths and newlines reached the
    file system. Every file the run writes lies inside -o, named from the safe form of the name."""
    import subprocess
    import sys

    src = tmp_path / "in"
    src.mkdir()
    path = _rewritten(archive, src / "x.ssp", _ssd_edit(b'version="1.0" name="fig12_proposed"',
                                                         f'version="1.0" name="{hostile}"'.encode()))
    out = tmp_path / "deep" / "out"
    res = subprocess.run([sys.executable, "-m", "armcosim", "run", path, "-o", str(out), "--no-report"],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    written = {p for p in tmp_path.rglob("*") if p.is_file()} - {Path(path)}
    assert written and all(out in p.parents for p in written), sorted(written)
    assert (out / f"{expected}.mcap").is_file(), sorted(written)
    assert not Path("/tmp/armcosim-absolute.mcap").exists()


def _corrupt_entry(src, dest, entry: str) -> str:
    """A copy whose ``entry`` has one byte changed in its compressed data (a CRC mismatch)."""
    import shutil

    shutil.copy(src, dest)
    with zipfile.ZipFile(dest) as z:
        info = z.getinfo(entry)
        start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
    data = bytearray(Path(dest).read_bytes())
    data[start + info.compress_size // 2] ^= 0xFF
    Path(dest).write_bytes(bytes(data))
    return str(dest)


@pytest.mark.parametrize("case, message", [
    ("crc", "an entry cannot be unpacked"),
    ("stop_inf", "stopTime = inf must be finite"),
    ("stop_huge", "a run holds at most 1,000,000,000 steps"),
    ("stop_not_whole", "does not divide stopTime = 0.0105 s"),
    ("dotted_component", "Component 'con.troller'"),
    ("slash_component", "Component 'a/b'"),
    ("nested_toml", "nested too deeply"),
    ("no_binary", "ArmPlant.fmu cannot be loaded here"),
    ("changed_guid", "ArmPlant.fmu refused to be instantiated (the GUID does not match"),
])
def test_a_hostile_archive_is_one_line_exit_2_and_leaves_no_log(archive, tmp_path, capsys, case, message):
    """Each of these was an internal error (exit 3), or ran 10^15 steps, or a silent rounding."""
    src = tmp_path / "in"
    src.mkdir()
    out = tmp_path / "out"
    if case == "crc":
        path = _corrupt_entry(archive, src / "x.ssp", "SystemStructure.ssd")
    elif case.startswith("stop_"):
        stop = {"stop_inf": "inf", "stop_huge": "1e12", "stop_not_whole": "0.0105"}[case]
        path = _rewritten(archive, src / "x.ssp", _ssd_re(rb'stopTime="[^"]*"', f'stopTime="{stop}"'.encode()))
    elif case.endswith("_component"):
        new = {"dotted_component": b"con.troller", "slash_component": b"a/b"}[case]
        path = _rewritten(archive, src / "x.ssp", _ssd_re(rb'name="controller"', b'name="' + new + b'"'))
    elif case in ("no_binary", "changed_guid"):
        path = _rewritten(archive, src / "x.ssp", _inner_fmu("ArmPlant", case))
    else:
        def deep(name, data):
            if name == "resources/armcosim-scenario.toml":
                data = data + b"\nx = " + b"[" * 5000 + b"]" * 5000 + b"\n"
            return name, data
        path = _rewritten(archive, src / "x.ssp", deep)
    err = _one_line_error(capsys, ["run", path, "-o", str(out)])
    assert message in err, err
    assert not list(out.glob("*.mcap")) if out.exists() else True


def _ssd_re(pattern: bytes, new: bytes):
    import re

    def change(name, data):
        if name == "SystemStructure.ssd":
            assert re.search(pattern, data), pattern
            data = re.sub(pattern, new, data, count=1)
        return name, data
    return change


def _inner_fmu(model: str, case: str):
    """The archive's ``model`` FMU without its binaries, or with another GUID in its description."""
    import io
    import re

    def change(name, data):
        if name.endswith(f"/{model}.fmu"):
            inner, out = zipfile.ZipFile(io.BytesIO(data)), io.BytesIO()
            with zipfile.ZipFile(out, "w") as z:
                for item in inner.infolist():
                    body = inner.read(item)
                    if case == "no_binary" and item.filename.startswith("binaries/"):
                        continue
                    if case == "changed_guid" and item.filename == "modelDescription.xml":
                        body = re.sub(rb'guid="[^"]*"', b'guid="{00000000-0000-0000-0000-000000000000}"', body)
                    z.writestr(item, body)
            data = out.getvalue()
        return name, data
    return change
