"""The command line's commands come from the layers that define them (entry points ``cosim.commands``): a command's
module is imported only when that command runs, one that cannot be imported is named and leaves the other commands
working, and a layer's own user mistakes end with exit code 2."""
import os
import subprocess
import sys
import tomllib
from importlib.metadata import EntryPoint, entry_points
from pathlib import Path

import pytest

import third_party_units
from cosim import cli

ROOT = Path(__file__).resolve().parents[1]
OWN = ["validate", "info", "simulate", "plot"]      # cosim's commands, for any FMU

PLUGIN = '''
from cosim.cli import command, user_errors


class HelloError(ValueError):
    pass


user_errors(HelloError)


@command("hello", "say hello", lambda p: p.add_argument("--fail", choices=("declared", "other")))
def cmd_hello(args):
    if args.fail == "declared":
        raise HelloError("hello: a mistake of this layer")
    if args.fail == "other":
        raise LookupError("not a user mistake")
    print("hello")
    return 0
'''


@pytest.fixture(scope="module")
def lowpass(tmp_path_factory):
    return third_party_units.build("LowPass", tmp_path_factory.mktemp("plugins"))


@pytest.fixture
def table(monkeypatch):
    """cosim's own commands only, as before any layer's module is imported; ``install({name: module})``
    stands for the installed entry points."""
    monkeypatch.setattr(cli, "COMMANDS", {n: cli.COMMANDS[n] for n in OWN})
    monkeypatch.setattr(cli, "UNAVAILABLE", {})
    monkeypatch.setattr(cli, "LAYER_ERRORS", [])

    def install(commands: dict, fmus: dict | None = None):
        eps = {cli.COMMAND_GROUP: [EntryPoint(n, v, cli.COMMAND_GROUP) for n, v in commands.items()],
               cli.FMU_GROUP: [EntryPoint(n, v, cli.FMU_GROUP) for n, v in (fmus or {}).items()]}
        monkeypatch.setattr(cli, "_installed", lambda group: eps[group])
    return install


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    """A module ``hello_layer_<n>`` on ``sys.path`` registering the command ``hello``; removed afterwards."""
    name = f"hello_layer_{os.getpid()}_{id(tmp_path)}"
    (tmp_path / f"{name}.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield name
    sys.modules.pop(name, None)


def run(capsys, argv):
    try:
        rc = cli.main([str(a) for a in argv])
    except SystemExit as exc:
        rc = exc.code
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return rc, out, err


def test_the_installed_commands_are_the_ones_pyproject_declares():
    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["entry-points"]
    for group in (cli.COMMAND_GROUP, cli.FMU_GROUP):
        installed = {ep.name: ep.value for ep in entry_points(group=group)}
        assert installed == declared[group], f"{group}: a stale install; reinstall (pip install -e .)"
    assert set(declared[cli.COMMAND_GROUP]).isdisjoint(OWN)
    for name, module in declared[cli.COMMAND_GROUP].items():     # each in the layer that defines it
        assert module in ("arm_app.commands", "study.commands"), name


def test_a_command_s_module_is_imported_only_when_that_command_runs(table, plugin, lowpass, capsys):
    table({"hello": plugin})
    assert run(capsys, ["info", lowpass])[0] == 0
    assert plugin not in sys.modules and "hello" not in cli.COMMANDS
    assert run(capsys, ["hello"]) == (0, "hello\n", "")
    assert plugin in sys.modules and list(cli.COMMANDS) == [*OWN, "hello"]


def test_a_layer_s_declared_user_errors_exit_2_and_no_other(table, plugin, capsys):
    table({"hello": plugin})
    assert run(capsys, ["hello", "--fail", "declared"]) == (2, "", "error: hello: a mistake of this layer\n")
    with pytest.raises(LookupError, match="not a user mistake"):
        cli.main(["hello", "--fail", "other"])


def test_a_command_whose_module_cannot_be_imported_is_named_and_the_others_run(table, plugin, lowpass, capsys):
    table({"broken": "no_such_layer_module.commands", "hello": plugin, "ghost": plugin})
    rc, out, err = run(capsys, ["broken", "exp1", "--set", "x=1"])
    assert (rc, out) == (2, "")
    assert err == ("error: python -m cosim broken is unavailable: no_such_layer_module.commands failed to import "
                   "(ModuleNotFoundError: No module named 'no_such_layer_module')\n")
    # a module that registers no command of its entry point's name
    assert run(capsys, ["ghost"])[2] == f"error: python -m cosim ghost is unavailable: {plugin} registers no " \
                                        f"command 'ghost'\n"
    assert run(capsys, ["info", lowpass])[0] == 0
    assert run(capsys, ["hello"])[:2] == (0, "hello\n")
    rc, out, _ = run(capsys, ["--help"])
    words = " ".join(out.split())
    assert rc == 0 and "broken unavailable: no_such_layer_module.commands failed to import (ModuleNotFoundError" \
        in words, out
    assert "hello say hello" in words and "info an FMU's model" in words, out


HALF = """
from cosim.cli import command


@command("half", "registered before its module fails")
def cmd_half(args):
    return helper()


import no_such_module_after_the_command
"""

BAD_ARGUMENTS = """
from cosim.cli import command


def arguments(p):
    raise RuntimeError("boom in arguments")


@command("badargs", "its arguments cannot be built", arguments)
def cmd_badargs(args):
    return 0
"""

TAKES_INFO = """
from cosim.cli import command


@command("info", "a layer's own info")
def cmd_info(args):
    return 0
"""


@pytest.fixture
def modules(tmp_path, monkeypatch):
    """``write(text)``: a module on ``sys.path`` with that text (its name returned); removed afterwards."""
    names = []

    def write(text: str) -> str:
        name = f"layer_{len(names)}_{os.getpid()}_{id(tmp_path)}"
        (tmp_path / f"{name}.py").write_text(text)
        names.append(name)
        return name
    monkeypatch.syspath_prepend(str(tmp_path))
    yield write
    for name in names:
        sys.modules.pop(name, None)


def test_a_command_whose_module_fails_after_registering_it_is_unavailable(table, modules, lowpass, capsys):
    half = modules(HALF)
    table({"half": half})
    rc, out, err = run(capsys, ["half"])
    assert (rc, out) == (2, "") and "half" not in cli.COMMANDS
    assert err == (f"error: python -m cosim half is unavailable: {half} failed to import (ModuleNotFoundError: "
                   "No module named 'no_such_module_after_the_command')\n")
    assert run(capsys, ["info", lowpass])[0] == 0


def test_a_command_whose_arguments_cannot_be_built_is_unavailable_and_the_help_lists_it(table, modules, plugin,
                                                                                     capsys):
    bad = modules(BAD_ARGUMENTS)
    table({"badargs": bad, "hello": plugin})
    rc, out, _ = run(capsys, ["--help"])
    words = " ".join(out.split())
    assert rc == 0 and f"badargs unavailable: {bad} could not build its arguments (RuntimeError: boom in " \
        "arguments)" in words, out
    assert "hello say hello" in words, out
    rc, out, err = run(capsys, ["badargs"])
    assert (rc, out) == (2, "") and "could not build its arguments (RuntimeError: boom in arguments)" in err, err
    assert run(capsys, ["hello"])[:2] == (0, "hello\n")


def test_a_layer_cannot_take_the_name_of_cosim_s_command(table, modules, lowpass, capsys):
    taker = modules(TAKES_INFO)
    table({"info": taker})
    with pytest.raises(ValueError, match=rf"the command 'info' of {taker} is registered already, by cosim.cli"):
        __import__(taker)
    assert cli.COMMANDS["info"].run.__module__ == "cosim.cli"
    assert run(capsys, ["info", lowpass])[0] == 0


def test_an_install_without_the_layers_commands_says_so(table, capsys):
    table({})
    rc, _, err = run(capsys, ["run", "exp1"])
    assert rc == 2 and err.startswith("note: no commands of the layers above cosim are installed (entry points "
                                      "cosim.commands)") and "invalid choice: 'run'" in err, err


def test_validate_without_files_takes_the_layers_fmus(table, lowpass, tmp_path, capsys):
    table({})
    rc, _, err = run(capsys, ["validate"])
    assert rc == 2 and err == "error: validate: name the FMU files (no installed layer provides FMUs)\n"
    table({}, {"mine": "no_such_layer_module:fmus"})
    rc, _, err = run(capsys, ["validate"])
    assert rc == 2 and err.startswith("error: validate: the FMUs of mine are unavailable: no_such_layer_module:fmus "
                                      "failed to import (ModuleNotFoundError"), err
    # two FMUs of one name in two folders: each checked and named
    (tmp_path / "copy").mkdir()
    copy = tmp_path / "copy" / lowpass.name
    copy.write_bytes(lowpass.read_bytes())
    rc, out, _ = run(capsys, ["validate", lowpass, copy])      # pythonfmu 0.7 declares no initial unknowns
    assert rc == 1 and [line for line in out.splitlines() if not line.startswith("  ")] == [
        f"{lowpass}: 1 problem(s)", f"{copy}: 1 problem(s)"], out


def test_an_installed_layer_is_found_through_its_distribution_s_entry_points(tmp_path, lowpass):
    """End to end through importlib.metadata: a distribution on ``sys.path`` whose entry points add a command
    and name a module that does not exist."""
    (tmp_path / "hello_layer.py").write_text(PLUGIN)
    info = tmp_path / "hello_layer-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: hello-layer\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[cosim.commands]\nhello = hello_layer\nbroken = no_such_layer_module\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(tmp_path)])}

    def cosim(*argv):
        return subprocess.run([sys.executable, "-m", "cosim", *map(str, argv)], cwd=ROOT, env=env,
                              capture_output=True, text=True, timeout=300)

    assert (cosim("hello").returncode, cosim("hello").stdout) == (0, "hello\n")
    broken = cosim("broken", "--anything")
    assert broken.returncode == 2 and broken.stderr == (
        "error: python -m cosim broken is unavailable: no_such_layer_module failed to import "
        "(ModuleNotFoundError: No module named 'no_such_layer_module')\n"), broken.stderr
    assert cosim("info", lowpass).returncode == 0
    listing = cosim("--help")
    assert listing.returncode == 0 and "say hello" in listing.stdout and "    run " in listing.stdout
