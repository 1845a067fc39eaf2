"""Command-line cases that once ended in a traceback, hung or went silent: each ends in exit 2 with a
message naming what is wrong, or is refused before anything runs."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.__main__ import main

ROOT = Path(__file__).resolve().parents[1]
QUICK = ["--stop-time", "0.05"]


def cli(capsys, argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def test_an_empty_out_is_refused(capsys):
    rc, _, err = cli(capsys, ["run", "exp2", "--out", ""] + QUICK)
    assert rc == 2 and "--out '': name a folder (--out . for the current one)" in err


@pytest.mark.parametrize("name", ["exp2.csv", "exp2.incomplete.csv"])
def test_a_folder_where_the_result_goes_is_refused(capsys, tmp_path, name):
    (tmp_path / name).mkdir()
    rc, _, err = cli(capsys, ["run", "exp2", "--out", tmp_path] + QUICK)
    assert rc == 2 and f"{tmp_path / name} is a folder; the result cannot be written there" in err, err


def test_an_unwritable_build_folder_is_named(capsys, monkeypatch):
    import arm_app.build

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied", "build/fmus/ArmPlant.fmu")

    monkeypatch.setattr(arm_app.build, "ensure_built", refuse)
    rc, _, err = cli(capsys, ["validate"])
    assert rc == 2 and err == "error: build/fmus/ArmPlant.fmu: Permission denied\n"


def test_sigint_while_the_libraries_load_is_one_line():
    """Ctrl-C while the layers' commands load (the SIGINT sent when the import of ``arm_app.commands`` starts,
    after ``python -m cosim`` began): one line, exit code 130, no traceback."""
    probe = ("import os, runpy, signal, sys\n"
             "class Interrupt:\n"
             "    def find_spec(self, name, path=None, target=None):\n"
             "        if name == 'arm_app.commands':\n"
             "            os.kill(os.getpid(), signal.SIGINT)\n"
             "        return None\n"
             "sys.meta_path.insert(0, Interrupt())\n"
             "sys.argv = ['cosim', '--help']\n"
             "runpy.run_module('cosim', run_name='__main__', alter_sys=True)\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert (p.returncode, p.stdout, p.stderr) == (130, "", "interrupted (SIGINT) while loading\n")


def test_a_sweep_spec_that_is_not_utf8(capsys, tmp_path):
    spec = tmp_path / "bad.toml"
    spec.write_bytes(b'scenario = "exp2"\n\xff\xfe = 1\n')
    rc, _, err = cli(capsys, ["sweep", spec, "--out", tmp_path / "o"])
    assert rc == 2 and f"spec {spec} is not UTF-8 text (byte 18: invalid start byte)" in err, err


def test_a_sweep_out_that_is_a_file(capsys, tmp_path):
    (tmp_path / "afile").write_text("x")
    rc, _, err = cli(capsys, ["sweep", ROOT / "examples" / "sweep_small.toml", "--out", tmp_path / "afile"])
    assert rc == 2 and "--out" in err and "afile: is a file, not a folder" in err, err


@pytest.mark.parametrize("body, pattern", [
    ('samples = 1000000000000\n[vary."plant.m_load"]\nuniform = [0.0, 30.0]\n',
     "the sweep has 1e+12 cases (1 grid points x 1000000000000 samples): at most 1e+06"),
    ("".join(f'[vary."plant.I2[{i}]"]\ngrid = [{", ".join(str(0.01 * k) for k in range(1, 101))}]\n' for i in (1, 2, 3))
     + '[vary."plant.m2"]\ngrid = [' + ", ".join(str(20.0 + k) for k in range(100)) + "]\n",
     "the sweep has 1e+08 cases (100 x 100 x 100 x 100 grid points x 1 samples): at most 1e+06"),
])
def test_a_huge_sweep_is_refused_up_front(capsys, tmp_path, body, pattern):
    spec = tmp_path / "huge.toml"
    spec.write_text('scenario = "exp2"\nbackend = "direct"\n' + body)
    rc, _, err = cli(capsys, ["sweep", spec, "--out", tmp_path / "o"])
    assert rc == 2 and pattern in err, err
    assert not (tmp_path / "o").exists()


def test_the_direct_master_names_a_diverging_plant(capsys, tmp_path):
    rc, _, err = cli(capsys, ["run", "exp2", "--master", "direct", "--set", "plant.m_load=1e308", "--out", tmp_path]
                     + QUICK)
    assert rc == 2 and err.startswith("error: plant state diverged to (nan, nan, nan, nan, nan, nan) under tau = ")
    assert err.rstrip().endswith(f"1 rows computed up to t = 0.0 s kept in {tmp_path / 'exp2.incomplete.csv'}"), err


def test_a_killed_runs_temporary_file_is_removed_and_reported(fmus, capsys, tmp_path):
    dead = tmp_path / ".exp2.csv.999999999.abcd.tmp"      # no process has this id
    old = tmp_path / ".exp2.csv.abcd1234.tmp"             # no process id in the name
    dead.write_text("time\n")
    old.write_text("time\n")
    rc, _, err = cli(capsys, ["run", "exp2", "--out", tmp_path] + QUICK)
    assert rc == 0, err
    assert not dead.exists() and old.exists()
    assert f"{dead}: removed the temporary result of a run that was killed (process 999999999)" in err
    assert f"{old}: a temporary result of an earlier run (remove it if no run is writing it)" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == [".exp2.csv.abcd1234.tmp", "exp2.csv"]
