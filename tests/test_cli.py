"""Every command-line mistake ends with exit code 2 and one message naming the unit, file or setting.

The cases run in-process through ``cosim.__main__.main`` (fast); each asserts the
exit code, the message and that no traceback was printed. Crafted archives: FMUs
that are empty, truncated, not zip or a directory; SSP files that are missing,
without an SSD, with a component source that is missing, absolute or climbs out
with ``../``, with a Real value ``abc``, with an entry whose declared size is huge
(a zip bomb's signature) or whose name climbs out of the target directory.
"""
import re
import shutil
import struct
import tempfile
import zipfile

import pytest

from cosim.__main__ import COMMANDS, build_parser, main
from cosim.fmu import FmuLoadError, FmuUnit
from arm_app.scenarios import build_scenario
from cosim.ssp import SSD_NAME, SspError, extract_ssp
from arm_app.systems import export_ssp, simulate_ssp

QUICK = ["--set", "t_end=0.01"]


def run_cli(capsys, argv):
    """``main(argv)``: (exit code, stderr); argparse's own errors exit through SystemExit."""
    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = exc.code
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return rc, err


def assert_one_error(capsys, argv, pattern):
    rc, err = run_cli(capsys, argv)
    assert rc == 2, err
    assert len(re.findall(r"^error: ", err, flags=re.M)) == 1, err
    assert re.search(pattern, err), err


# ---------------------------------------------------------------------------- crafted files
@pytest.fixture(scope="module")
def bad_fmus(tmp_path_factory, fmus):
    d = tmp_path_factory.mktemp("bad_fmus")
    (d / "empty.fmu").write_bytes(b"")
    (d / "notzip.fmu").write_text("hello\n")
    (d / "dir.fmu").mkdir()
    (d / "truncated.fmu").write_bytes(fmus["ArmPlant"].read_bytes()[:100_000])
    return d


@pytest.fixture(scope="module")
def good_ssp(tmp_path_factory, fmus):
    return export_ssp(build_scenario("exp2", "mass", {"t_end": 0.01}), tmp_path_factory.mktemp("ssp") / "good.ssp",
                      fmus)


def rewrite_ssp(src, dst, ssd=lambda text: text, extra=(), drop=()):
    """A copy of the SSP ``src`` with its SSD text changed by ``ssd``, entries ``drop`` left out and
    ``extra`` ``(name, bytes)`` entries added."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            if info.filename in drop:
                continue
            data = zin.read(info)
            zout.writestr(info.filename, ssd(data.decode()).encode() if info.filename == SSD_NAME else data)
        for name, data in extra:
            zout.writestr(name, data)
    return dst


def declare_size(path, entry, size):
    """Patch the uncompressed size that the zip's central directory declares for ``entry``."""
    raw = bytearray(path.read_bytes())
    i = 0
    while True:
        i = raw.find(b"PK\x01\x02", i)
        assert i >= 0, entry
        n = struct.unpack_from("<H", raw, i + 28)[0]
        if raw[i + 46:i + 46 + n].decode() == entry:
            struct.pack_into("<I", raw, i + 24, size)
            break
        i += 4
    path.write_bytes(bytes(raw))


# ---------------------------------------------------------------------------- settings
@pytest.mark.parametrize("argv, pattern", [
    (["--set", "t_end=1e9"], r"t_end / h = .*1e\+12 steps: at most 1e\+08 steps"),
    (["--master", "fmpy", "--set", "t_end=1e9"], r"t_end / h = .*1e\+12 steps: at most 1e\+08 steps"),
    (["--set", "h=1e-300"], r"t_end / h = 4\.0 / 1e-300 = 4e\+300 steps"),
    (["--set", "h=5e-324"], r"t_end / h = 4\.0 / 5e-324 = inf steps"),
    (["--set", "bogus.x=1"], r"unknown parameter 'bogus\.x': no unit 'bogus' \(units: plant, controller, "
                             r"trajectory\)"),
    (["--set", "trajectory.accel=0.4"], r"unknown parameter 'trajectory\.accel': the FMU variable is "
                                        r"trajectory\.lift\.accel"),
    (["--set", "controller.estimator_kind=iv"], r"unknown parameter 'controller\.estimator_kind': the FMU "
                                                r"variable is controller\.estimator"),
    (["--set", "plant.substeps=2", "--set", "substeps=2"], r"plant\.substeps is given twice \(substeps is "
                                                           r"plant\.substeps\)"),
    (["--set", "plant.substeps=abc"], r"substeps must be an integer in \[1, 1000\], got 'abc'"),
    (["--set", "substeps=abc"], r"substeps must be an integer in \[1, 1000\], got 'abc'"),
    (["--set", "substeps=1e9"], r"substeps must be an integer in \[1, 1000\], got 1000000000\.0"),
    (["--set", "substeps=inf"], r"substeps must be an integer in \[1, 1000\], got inf"),
    (["--set", "plant.q0[2]=nan"], r"plant\.q0\[2\] must be a finite number, got nan"),
    (["--set", "plant.qd0[1]=inf"], r"plant\.qd0\[1\] must be a finite number, got inf"),
    (["--set", "plant.q0=1"], r"plant\.q0 is a vector: set plant\.q0\[1\.\.3\]"),
    (["--set", "t_end"], r"--set expects NAME=VALUE, got 't_end'"),
    (["--master", "fmpy", "--set", "robot.fmu=x.fmu"], r"--set robot\.fmu: no unit 'robot' \(units: plant, "),
])
def test_bad_setting_names_it(capsys, argv, pattern):
    assert_one_error(capsys, ["run", "exp2", "--out", "unused"] + argv, pattern)


@pytest.mark.parametrize("master", ["direct", "fmpy"])
def test_unwritable_output_folder_is_named(capsys, tmp_path, master):
    (tmp_path / "file").write_text("not a folder")
    assert_one_error(capsys, ["run", "exp2", "--master", master, "--out", str(tmp_path / "file")] + QUICK,
                     r"--out .*/file: is a file, not a folder")


def test_unwritable_ssp_file_is_named(capsys, tmp_path):
    (tmp_path / "file").write_text("not a folder")
    assert_one_error(capsys, ["export-ssp", "exp2", str(tmp_path / "file" / "x.ssp")],
                     r"cannot write SSP file .*file/x\.ssp: ")
    assert [p.name for p in tmp_path.iterdir()] == ["file"]


def test_memory_bound_is_checked_before_allocation():
    """1e8 steps are allowed (the command line streams them to disk), but a result held in memory
    would need 16.4 GiB: simulate_direct without an observer refuses before the first step."""
    from arm_app.direct import simulate_direct
    from cosim.results import ResultSizeError
    from arm_app.scenarios import build_scenario

    with pytest.raises(ResultSizeError, match=r"100000001 rows x 22 columns need 16\.4 GiB in memory "
                                              r"\(at most 2 GiB\)"):
        simulate_direct(build_scenario("exp2", "mass", {"t_end": 1e5}))


# ---------------------------------------------------------------------------- FMU files
@pytest.mark.parametrize("name, pattern", [
    ("empty.fmu", r"is not a zip archive"),
    ("notzip.fmu", r"is not a zip archive"),
    ("truncated.fmu", r"is not a zip archive"),
    ("dir.fmu", r"is a directory, not a file"),
])
def test_bad_fmu_names_unit_and_file(capsys, bad_fmus, name, pattern):
    assert_one_error(capsys, ["run", "exp2", "--master", "fmpy", "--set", f"plant.fmu={bad_fmus / name}"] + QUICK,
                     rf"unit 'plant': FMU {re.escape(str(bad_fmus / name))} {pattern}")


def test_missing_fmu(capsys):
    assert_one_error(capsys, ["run", "exp2", "--master", "fmpy", "--set", "plant.fmu=/nonexistent.fmu"] + QUICK,
                     r"unit 'plant': FMU /nonexistent\.fmu does not exist")


def test_fmu_without_binary_fails_to_load_and_leaves_no_directory(fmus, tmp_path, monkeypatch):
    broken = tmp_path / "NoBinary.fmu"
    with zipfile.ZipFile(fmus["ArmPlant"]) as zin, zipfile.ZipFile(broken, "w") as zout:
        for info in zin.infolist():
            if not info.filename.startswith("binaries/"):
                zout.writestr(info, zin.read(info))
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    with pytest.raises(FmuLoadError, match=r"NoBinary\.fmu: cannot load its binary"):
        FmuUnit(broken, "plant")
    assert list(scratch.iterdir()) == []


# ---------------------------------------------------------------------------- SSP files
def test_ssp_with_a_corrupt_fmu_swapped_in_applies_the_swap(capsys, good_ssp, bad_fmus):
    assert_one_error(capsys, ["run", "--master", "fmpy", "--ssp", str(good_ssp),
                              "--set", f"plant.fmu={bad_fmus / 'truncated.fmu'}"] + QUICK,
                     r"unit 'plant': FMU .*truncated\.fmu is not a zip archive")


@pytest.mark.parametrize("argv, pattern", [
    (["--set", "bogus.x=1"], r"--set bogus\.x: no component 'bogus' in SSP file"),
    (["--set", "bogus.fmu=x.fmu"], r"--set bogus\.fmu: no component 'bogus' in SSP file"),
    (["--set", "plant.substeps=abc"], r"unit 'plant': substeps = 'abc' is not an Integer"),
    (["--set", "plant.m_load=abc"], r"unit 'plant': m_load = 'abc' is not a Real"),
    (["--set", "controller.integral[1]=2"], r"unit 'controller': integral\[1\] = 2\.0 is not a Boolean"),
    (["--set", "plant.nothing=1"], r"unit 'plant': no variable 'nothing' in ArmPlant\.fmu"),
])
def test_ssp_raw_setting_names_it(capsys, good_ssp, argv, pattern):
    assert_one_error(capsys, ["run", "--master", "fmpy", "--ssp", str(good_ssp)] + QUICK + argv, pattern)


def test_missing_ssp_and_ssd(capsys, tmp_path, good_ssp, bad_fmus):
    assert_one_error(capsys, ["run", "--master", "fmpy", "--ssp", str(tmp_path / "missing.ssp")],
                     r"SSP file .*missing\.ssp does not exist")
    assert_one_error(capsys, ["run", "--master", "fmpy", "--ssp", str(bad_fmus / "dir.fmu")],
                     r"SSP file .*dir\.fmu is a directory")
    assert_one_error(capsys, ["run", "--master", "fmpy", "--ssp", str(bad_fmus / "notzip.fmu")],
                     r"SSP file .*notzip\.fmu is not a zip archive")
    no_ssd = rewrite_ssp(good_ssp, tmp_path / "nossd.ssp", drop={SSD_NAME})
    assert_one_error(capsys, ["run", "--master", "fmpy", "--ssp", str(no_ssd)],
                     r"SSP file .*nossd\.ssp has no SystemStructure\.ssd")


def test_ssp_real_value_abc_names_component_and_parameter(capsys, tmp_path, good_ssp):
    bad = rewrite_ssp(good_ssp, tmp_path / "abc.ssp",
                      ssd=lambda t: re.sub(r'(name="m_load"><ssv:Real value=")[^"]*', r"\1abc", t, count=1))
    assert_one_error(capsys, ["run", "--master", "fmpy", "--ssp", str(bad)] + QUICK,
                     r"SSP file .*abc\.ssp: component 'plant': parameter 'm_load': 'abc' is not a valid Real")


@pytest.mark.parametrize("source, pattern", [
    ("resources/Missing.fmu", r"source 'resources/Missing\.fmu': no such file in the archive"),
    ("ABSOLUTE", r"source '/.*ArmPlant\.fmu' points outside the archive"),
    ("../ArmPlant.fmu", r"source '\.\./ArmPlant\.fmu' points outside the archive"),
    ("resources/../../ArmPlant.fmu", r"source .resources/\.\./\.\./ArmPlant\.fmu. points outside the archive"),
    ("file:///etc/passwd", r"source 'file:///etc/passwd' is not a file inside the archive \(scheme 'file'\)"),
])
def test_ssp_component_source_is_confined_to_the_archive(capsys, tmp_path, good_ssp, fmus, source, pattern):
    shutil.copy(fmus["ArmPlant"], tmp_path / "ArmPlant.fmu")       # a real FMU just outside the archive
    source = str(fmus["ArmPlant"]) if source == "ABSOLUTE" else source
    bad = rewrite_ssp(good_ssp, tmp_path / "src.ssp",
                      ssd=lambda t: t.replace('source="resources/ArmPlant.fmu"', f'source="{source}"'))
    assert_one_error(capsys, ["run", "--master", "fmpy", "--ssp", str(bad)] + QUICK,
                     r"SSP file .*src\.ssp: component 'plant': " + pattern)


def test_ssp_archive_is_checked_before_anything_is_extracted(tmp_path, good_ssp, monkeypatch):
    bomb = rewrite_ssp(good_ssp, tmp_path / "bomb.ssp", extra=[("resources/bomb.bin", b"0" * 1000)])
    declare_size(bomb, "resources/bomb.bin", 0xFFFF_FFF0)                # declares 4 GiB
    climb = rewrite_ssp(good_ssp, tmp_path / "climb.ssp", extra=[("../escaped.txt", b"x")])
    absolute = rewrite_ssp(good_ssp, tmp_path / "abs.ssp", extra=[("/tmp/escaped.txt", b"x")])
    dest = tmp_path / "dest"
    dest.mkdir()
    with pytest.raises(SspError, match=r"entry 'resources/bomb\.bin' declares 4294967280 bytes uncompressed "
                                       r"\(at most 1073741824 per entry\)"):
        extract_ssp(bomb, dest)
    with pytest.raises(SspError, match=r"entry '\.\./escaped\.txt' would be extracted outside"):
        extract_ssp(climb, dest)
    with pytest.raises(SspError, match=r"entry '/tmp/escaped\.txt' would be extracted outside"):
        extract_ssp(absolute, dest)
    with pytest.raises(SspError, match=r"in all \(at most 1000\)"):
        extract_ssp(good_ssp, dest, max_total_bytes=1000)
    with pytest.raises(SspError, match=r"entries \(at most 2\)"):
        extract_ssp(good_ssp, dest, max_entries=2)
    assert list(dest.iterdir()) == [] and not (tmp_path / "escaped.txt").exists()
    # and through the master: refused, and the temporary directory is gone
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    sc = build_scenario("exp2", "mass", {"t_end": 0.01})
    for path in (bomb, climb, absolute):
        with pytest.raises(SspError, match="unsafe archive"):
            simulate_ssp(path, sc)
    assert list(scratch.iterdir()) == []


def test_failed_runs_leave_no_temporary_directory(capsys, tmp_path, good_ssp, bad_fmus, monkeypatch):
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    for extra in (["--set", f"plant.fmu={bad_fmus / 'empty.fmu'}"], ["--set", "plant.m_load=abc"],
                  ["--set", "plant.q0[3]=0"]):                   # the last one fails in doStep, after loading
        rc, err = run_cli(capsys, ["run", "--master", "fmpy", "--ssp", str(good_ssp),
                                   "--out", str(tmp_path / "out")] + QUICK + extra)
        assert rc == 2, err
    assert list(scratch.iterdir()) == []


# ---------------------------------------------------------------------------- the parser
def test_every_subcommand_is_registered_once():
    text = build_parser().format_help()          # loads every installed layer's commands
    where = {name: getattr(c, "run", getattr(c, "add", None)).__module__ for name, c in COMMANDS.items()}
    assert where == {**dict.fromkeys(["validate", "info", "simulate", "plot"], "cosim.cli"),
                     **dict.fromkeys(["run", "export-ssp", "native-env"], "arm_app.commands"), "sweep": "arm_app.sweep",
                     **dict.fromkeys(["demo", "poles", "compare"], "study.commands")}
    for name in COMMANDS:
        assert re.search(rf"^    {name} ", text, flags=re.M), name
