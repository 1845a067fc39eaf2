"""Every script in examples/ runs, and says what its docstring promises."""
import importlib
import sys
from pathlib import Path

import pytest
from conftest import require

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture()
def example(monkeypatch, fmus):
    monkeypatch.syspath_prepend(str(EXAMPLES))

    def load(name):
        sys.modules.pop(name, None)
        return importlib.import_module(name)
    return load


def test_every_example_is_tested():
    tested = {"closed_loop", "swap_plant", "payload_study", "sweep_api"}
    assert {p.stem for p in EXAMPLES.glob("*.py")} == tested


def test_closed_loop_by_hand_equals_the_direct_simulation(example, capsys):
    assert example("closed_loop").main() == 0.0
    assert "largest z deviation 288.2 mm" in capsys.readouterr().out


def test_swapped_plant_agrees_to_round_off(example):
    require("pinocchio")
    assert example("swap_plant").main() < 1e-12


def test_payload_study_grows_with_the_payload(example):
    rows = example("payload_study").main()
    largest = [rows[m][0] for m in sorted(rows)]
    assert largest == sorted(largest) and largest[0] < 1e-3
    assert rows[20.0][1] == pytest.approx(-0.2773, abs=5e-4)   # docs/reproduction.md: 277.3 mm at 4 s


@pytest.mark.slow
def test_sweep_api_ranks_the_integral_gains(example, tmp_path):
    table = example("sweep_api").main(["--out", str(tmp_path / "sweep"), "--workers", "2"])
    assert set(table) == {-350.0, -141.0, -50.0}
    # the paper's K_I = -350 is at the stability limit once the load has inertia: the rule holds better
    assert table[-350.0][1] > table[-141.0][1]
