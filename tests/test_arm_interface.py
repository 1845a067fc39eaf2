"""A new kind of arm goes through the plant and controller cores without editing them: the cores name no concrete
model class and choose nothing by an arm's type (read from the source); they take what every description and model
provides (``docs/architecture.md``, "What an arm provides"), and an arm of a kind they have never seen runs through
them to the bit of the arm it is made of."""
import ast
import math
from dataclasses import dataclass
from pathlib import Path

import pytest

from fmu_controller.controller import ControllerConfig, TaskSpaceControllerCore
from fmu_plant.arm import ArmModel, ArmParams, InvalidParameterError
from fmu_plant.chain import ChainBatch, ChainKernels, ChainModel, load_description
from fmu_plant.plant import ArmPlantCore, batch_model, plant_model

ROOT = Path(__file__).resolve().parents[1]
CORES = ("fmu_plant/plant.py", "fmu_controller/controller.py")
# the classes of one kind of arm: its models (one case, a batch), its equations and its description type
MODELS = {"ArmModel", "ArmBatch", "ArmEquations", "ArmParams", "ChainModel", "ChainBatch", "ChainEquations",
          "ChainDescription"}
DEFAULTS = {"ArmParams", "ArmEquations"}    # the default arm (and its declared table sizes) the cores may name


def code_names(path: Path) -> tuple[set, list]:
    """The names ``path``'s code uses (docstrings and strings aside: loaded, imported, attributes), and the
    classes it tests an object's type against (``isinstance``, ``issubclass``, ``type(x) is C``)."""
    tree = ast.parse(path.read_text())
    names, tested = set(), []
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            names.add(node.id)
        elif isinstance(node, ast.Attribute):
            names.add(node.attr)
        elif isinstance(node, ast.alias):
            names.add(node.name.split(".")[-1])
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in ("isinstance",
                                                                                                 "issubclass"):
            tested += [n.id for n in ast.walk(node.args[1]) if isinstance(n, ast.Name)]
        elif isinstance(node, ast.Compare) and isinstance(node.left, ast.Call) \
                and isinstance(node.left.func, ast.Name) and node.left.func.id == "type":
            tested += [n.id for c in node.comparators for n in ast.walk(c) if isinstance(n, ast.Name)]
    return names, tested


@pytest.mark.parametrize("core", CORES)
def test_a_core_names_no_concrete_model_and_tests_no_arms_type(core):
    names, tested = code_names(ROOT / core)
    assert {"CompiledFunction", "model"} <= names                             # the check reads the code
    assert sorted(names & (MODELS - DEFAULTS)) == []
    assert sorted(set(tested) & MODELS) == []
    assert sorted(names & {"chain", "chain_kernel"}) == []                      # nor a module of one kind of arm


def test_the_check_finds_a_type_dispatch(tmp_path):
    """What the check refuses: a core that chooses by the model's class."""
    code = tmp_path / "core.py"
    code.write_text("from fmu_plant.arm import ArmParams\n\ndef f(m, p):\n"
                    "    return type(m) is Other or isinstance(p, ArmParams)\n")
    names, tested = code_names(code)
    assert sorted(tested) == ["ArmParams", "Other"]
    assert "ArmParams" in names


class MirrorModel(ChainModel):
    """A model of a new kind (the cores have never seen its class): a chain's equations, its own type."""


class TracedMirrorModel(ChainModel):
    """The same, declaring that its compiled functions are the chain's (its equations are)."""

    kernels_of = ChainKernels


@dataclass(frozen=True)
class MirrorDescription:
    """A description of a new kind: what every arm's description provides, of a chain's data."""

    chain: object
    traced: bool = False

    arm = property(lambda self: f"mirror-{self.chain.name}")
    n = property(lambda self: self.chain.n)
    m = property(lambda self: self.chain.m)
    task = property(lambda self: self.chain.task)
    tau_max = property(lambda self: self.chain.tau_max)

    def model(self):
        return (TracedMirrorModel if self.traced else MirrorModel)(self.chain)

    @staticmethod
    def batch_model(cases):
        return ChainBatch([c.chain for c in cases])


PLANAR = load_description("planar2")


def run_plant(description, steps=400):
    core = ArmPlantCore(description, q0=PLANAR.start, qd0=(0.3, -0.2))
    out = []
    for k in range(steps):
        core.grip(0.0 if 150 <= k < 300 else 1.0)          # open, then a capture
        core.step((30.0 + 70.0 * math.sin(3e-3 * k), 45.0 * math.cos(5e-3 * k)), 1e-3)
        out.append((core.x, core.tip()))
    return core, out


@pytest.mark.parametrize("traced", [False, True])
def test_a_plant_of_a_new_kind_of_arm_runs_through_the_core_to_the_bit(traced):
    chain, expected = run_plant(PLANAR)
    assert chain.kernel is not None and chain.tip_kernel is not None
    core, got = run_plant(MirrorDescription(PLANAR, traced))
    assert type(core.model).__name__ == ("TracedMirrorModel" if traced else "MirrorModel")
    # its own equations: the Python path; declared as the chain's: the chain's compiled functions
    assert (core.kernel, core.tip_kernel) == ((chain.kernel, chain.tip_kernel) if traced else (None, None))
    assert got == expected


@pytest.mark.parametrize("traced", [False, True])
def test_a_controller_of_a_new_kind_of_arm_runs_through_the_core_to_the_bit(traced):
    chain = TaskSpaceControllerCore(ControllerConfig(nominal=PLANAR, integral=True))
    core = TaskSpaceControllerCore(ControllerConfig(nominal=MirrorDescription(PLANAR, traced), integral=True))
    assert core.config.tau_max == chain.config.tau_max == PLANAR.tau_max
    assert (core.kernel is not None) is traced and chain.kernel is not None
    q, qd = PLANAR.start, (0.2, -0.1)
    p = tuple(float(v) for v in ChainModel(PLANAR).tip_position(q))
    for k in range(50):
        refs = ((p[0] + 1e-3 * k, p[1] - 2e-3 * k), (0.01, -0.02), (0.1, 0.0))
        a, b = chain.output(q, qd, *refs), core.output(q, qd, *refs)
        assert (a.tau, a.e, a.u, a.saturated) == (b.tau, b.e, b.u, b.saturated), k
        assert chain.advance(1e-3) == core.advance(1e-3) and chain.z == core.z


def test_what_is_not_a_description_is_refused_by_name():
    with pytest.raises(InvalidParameterError, match=r"^a plant's arm is an ArmParams or a ChainDescription, got str$"):
        plant_model("planar2")
    with pytest.raises(InvalidParameterError, match=r"^a batch's arm is an ArmParams or a ChainDescription, got int$"):
        batch_model([3])
    with pytest.raises(InvalidParameterError, match=r"^nominal must be ArmParams or a ChainDescription, got dict$"):
        ControllerConfig(nominal={})


def test_each_description_provides_the_interface():
    for description, model, arm, task in ((ArmParams(), ArmModel, None, ("x", "y", "z")),
                                          (PLANAR, ChainModel, "planar2", ("x", "z"))):
        m = description.model()
        assert type(m) is model and (description.n, description.m) == (m.n, m.m) and m.m == len(task)
        assert (description.arm, description.task, tuple(description.tau_max)) == (arm, task, tuple(m.tau_max))
        assert m.kernels is not None and len(batch_model([description, description])) == 2
