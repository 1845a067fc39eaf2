"""The README's examples run as written: its Python blocks, in order, in one namespace."""
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

import third_party_units
from cosim.master import CoSimulation, StartWarning, System, Unit
from arm_app.scenarios import SCENARIOS, build_scenario
from arm_app.systems import scenario_system

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README, flags=re.S)


def sh_block_after(text: str) -> list[str]:
    """The command lines of the first ``sh`` block after ``text`` in the README (continuations joined)."""
    block = re.search(r"```sh\n(.*?)```", README[README.index(text):], flags=re.S).group(1)
    return [line.split("  #")[0].strip() for line in re.sub(r"\n\s+(?=\[|--)", " ", block).splitlines()
            if line.strip()]


def test_every_command_and_option_of_the_readme_exists():
    from cosim.__main__ import build_parser

    parsers = build_parser()._subparsers._group_actions[0].choices
    lines = sh_block_after("## Command line")
    assert len(lines) >= 12
    for line in lines:
        words = line.split()
        assert words[:3] == ["python", "-m", "cosim"], line
        options = {o for a in parsers[words[3]]._actions for o in a.option_strings}
        for flag in re.findall(r"(--[a-z][a-z-]*)", line):
            assert flag in options, (line, flag)
    targets = set(re.findall(r"^([a-z]+):", (ROOT / "Makefile").read_text(), flags=re.M))
    for target in re.findall(r"`?make ([a-z]+)", README):
        assert target in targets, target


@pytest.mark.slow
def test_the_readme_python_blocks_run_in_order(fmus, tmp_path, monkeypatch):
    from cosim.__main__ import main

    third_party_units.build("LowPass", tmp_path)
    monkeypatch.chdir(tmp_path)
    for line in sh_block_after("A result in three lines"):      # the commands the plot block reads
        assert main(line.split()[3:]) == 0, line
    assert (tmp_path / "z.png").is_file()
    namespace: dict = {}
    blocks = python_blocks()
    assert len(blocks) >= 3
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for i, block in enumerate(blocks):
            exec(compile(block, f"README.md python block {i + 1}", "exec"), namespace)
            assert "result" not in namespace or namespace["result"]["time"][0] == 0.0
    assert (tmp_path / "z.png").stat().st_size > 1000
    starts = [str(w.message) for w in caught if w.category is StartWarning]
    assert starts == [], starts       # every block starts on its reference


@pytest.mark.parametrize("name", SCENARIOS)
def test_every_scenario_built_as_the_readme_says_starts_on_its_reference(fmus, name):
    sc = build_scenario(name, overrides={"t_end": 0.05})
    axes = range(1, len(sc.task) + 1)           # the arm's task axes: x, y, z or a planar arm's x, z
    with warnings.catch_warnings():
        warnings.simplefilter("error", StartWarning)
        r = CoSimulation(scenario_system(sc, fmus), h=sc.h, record=[f"plant.p[{i}]" for i in axes]
                         + [f"trajectory.p_ref[{i}]" for i in axes]).run(t_end=sc.t_end)
    gap = max(abs(r[f"plant.p[{i}]"][0] - r[f"trajectory.p_ref[{i}]"][0]) for i in axes)
    assert gap < 1e-9, gap


def hand_loop(fmus, trajectory: int) -> System:
    units = (Unit("plant", fmus["ArmPlant"]), Unit("controller", fmus["TaskSpaceController"]),
             Unit("trajectory", fmus["TaskTrajectory"], {"scenario": trajectory}))
    system = System(units, ())
    for a, b in (("plant.q", "controller.q"), ("plant.qd", "controller.qd"), ("controller.tau", "plant.tau"),
                 ("trajectory.p_ref", "controller.p_ref"), ("trajectory.v_ref", "controller.v_ref"),
                 ("trajectory.a_ref", "controller.a_ref")):
        system = system.connect(a, b)
    return system


def test_a_hand_written_loop_with_a_wrong_start_pose_warns_at_start(fmus):
    with pytest.warns(StartWarning, match=r"unit 'controller' at start: the tip starts 0\.324 m from the "
                                          r"reference p_ref .* set plant\.q0"):
        r = CoSimulation(hand_loop(fmus, 1), h=1e-3, record=["plant.p[1]"]).run(t_end=0.01)
    assert np.isfinite(r["plant.p[1]"]).all()      # a warning: the run goes on


def test_a_hand_written_loop_on_its_reference_does_not_warn(fmus):
    with warnings.catch_warnings():
        warnings.simplefilter("error", StartWarning)
        CoSimulation(hand_loop(fmus, 2), h=1e-3, record=["plant.p[1]"]).run(t_end=0.01)
