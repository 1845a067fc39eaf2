"""The experiments as scenarios: plant, controller, trajectory and run settings, for the paper's arm and for every
arm described as data (``fmu_plant/arms/<arm>.toml``: the scenario ``<arm>-lift``).

A scenario is structure only (what is simulated); :mod:`arm_app.direct` executes it.
Parameters are the FMUs' variables by their names, ``INSTANCE.NAME`` with FMI-style indices of any number of
digits (``plant.m_load``, ``plant.q0[2]``, ``controller.K_I[3]``, ``controller.estimator``,
``controller.nominal.m2``, ``trajectory.lift.accel``, ``plant.substeps``), and run settings without an instance
(:data:`RUN_SETTINGS`): one check and translation for every arm, :func:`fmu_overrides`; ``docs/cosim.md``.

May import: :mod:`fmu_common.params`, :mod:`fmu_plant`, :mod:`fmu_controller`, :mod:`fmu_trajectory`,
:mod:`cosim.results`.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, fields, replace

from fmu_controller.controller import ControllerConfig, TaskSpaceControllerCore
from fmu_controller.joint_controller import JointControllerConfig, JointControllerCore
from fmu_common.params import Nested, ParameterTable
from fmu_controller.parameters import (CONTROLLER_TABLE, GAIN_PARAMS, JOINT_CONTROLLER_TABLE,
                                       described_controller_table)
from fmu_plant.arm import ArmEquations, ArmParams, InvalidParameterError
from fmu_plant.chain import ARMS_DIR, ChainDescription, load_description
from fmu_plant.parameters import PLANT_TABLE, SUBSTEPS, PlantConfig, chain_plant_table
from fmu_plant.sensor import SensorModel
from fmu_plant.plant import INTEGRATORS
from fmu_trajectory.parameters import TRAJECTORY_TABLE
from fmu_trajectory.trajectory import BASE_AXES, make_trajectory

from cosim.results import MAX_STEPS

__all__ = ["Scenario", "SCENARIOS", "PAPER_SCENARIOS", "ARM_SCENARIOS", "LIFT", "lift_start", "described_lift",
           "PICK_TIME", "PLACE_TIME", "PICK_MASS", "PICK_PLACE_EVENTS", "RUN_SETTINGS",
           "build_scenario", "fmu_overrides", "parse_name"]

PAPER_SCENARIOS = ("exp1", "exp2", "exp2-integral", "exp2-estimation", "exp2-pick-place")
# every arm described as data (fmu_plant/arms/<arm>.toml) has the scenario <arm>-lift: scenario name -> arm
ARM_SCENARIOS = {f"{p.stem}-lift": p.stem for p in sorted(ARMS_DIR.glob("*.toml"))}
SCENARIOS = PAPER_SCENARIOS + tuple(ARM_SCENARIOS)
# <arm>-lift: the lift of exp2 scaled to a small arm (0.18 m up, from the tip's start pose), FMU variable names
LIFT = {"lift.accel": 0.5, "lift.t_acc": 0.4, "lift.t_cruise": 0.5, "lift.t_start": 0.2}
LIFT_T_END = 2.0
# exp2-pick-place: the lift of exp2 with the plant's gripper (its input ``grip``) open at the start, closed on the
# resting PICK_MASS payload at PICK_TIME (during the lift) and opened at PLACE_TIME (at rest at the end pose): timed
# events on plant.grip; the payload estimated online (the IV estimator, forgetting at 15 rad/s)
PICK_TIME, PLACE_TIME, PICK_MASS = 0.5, 3.0, 20.0
PICK_PLACE_EVENTS = ((0.0, "plant", "grip", 0.0), (PICK_TIME, "plant", "grip", 1.0), (PLACE_TIME, "plant", "grip", 0.0))
# the run setting ``controller``; ``task-space-estimation`` is the task-space controller with the online
# payload estimate instead of integral action (the controller of exp2-estimation, in any scenario)
CONTROLLERS = ("task-space", "joint-pid", "computed-torque", "task-space-estimation")
PAPER_K_I = -350.0   # the paper's K_I = 350, with the stable sign of u = ... + K_I * int(p - p_ref)


@dataclass(frozen=True)
class Scenario:
    """One experiment: what is simulated and how (structure only, no state)."""

    name: str
    trajectory_kind: str
    trajectory: object
    plant: ArmParams | ChainDescription     # the paper's arm or an arm described as data (``arm``)
    controller: object          # ControllerConfig (its nominal the kind of plant) or JointControllerConfig
    q0: tuple
    qd0: tuple = (0.0, 0.0, 0.0)
    t_end: float = 4.0
    h: float = 1e-3
    substeps: int = 1
    integrator: str = "rk4"
    elbow: str = "up"
    # (time, instance, variable, value): values set during the run, before the step from the first t_n >= time
    # (the plant's gripper input ``plant.grip``, its tunable ``plant.m_load``; any unit's through the FMUs)
    events: tuple = ()
    sensor: SensorModel = SensorModel()      # the plant's measurement noise and quantisation (none)

    @property
    def controller_kind(self) -> str:
        if isinstance(self.controller, ControllerConfig):
            return "task-space"
        return "joint-pid" if self.controller.law == "pid" else "computed-torque"

    def make_controller(self):
        """A fresh controller core for this scenario's configuration."""
        if isinstance(self.controller, ControllerConfig):
            return TaskSpaceControllerCore(self.controller)
        return JointControllerCore(self.controller)

    @property
    def n_steps(self) -> int:
        """Number of communication steps: ``t_end = n_steps * h`` (rounded)."""
        return int(round(self.t_end / self.h))

    @property
    def arm(self) -> str | None:
        """The name of the described arm the scenario runs (``fmu_plant/arms/<arm>.toml``), None: the paper's
        (its description's ``arm``)."""
        return self.plant.arm

    @property
    def task(self) -> tuple:
        """The task axes of the arm's tip (``p``, ``p_ref`` have one entry per axis): x, y, z or the chain's."""
        return self.plant.task

    @property
    def tau_max(self) -> tuple:
        """The plant's torque limits, one per joint, N m (the paper arm's ``tau_max``, a described arm's joints')."""
        return tuple(self.plant.tau_max)

    def model(self, arm=None):
        """The model (:class:`~fmu_plant.arm.ArmModel`, :class:`~fmu_plant.chain.ChainModel`, ...) of the arm's
        description ``arm`` (its ``model()``; default: the plant's; the controller's: its ``nominal``)."""
        return (self.plant if arm is None else arm).model()

    def reference(self):
        """``t -> (p_ref, v_ref, a_ref)`` along the arm's task axes (:attr:`task`): the trajectory's references in
        base x, y, z, each the components of the task axes (as the arm's trajectory FMU outputs them)."""
        evaluate = self.trajectory.evaluate
        pick = tuple(BASE_AXES.index(a) for a in self.task)
        if pick == tuple(range(len(BASE_AXES))):
            return evaluate

        def along_task(t):
            return tuple(tuple(c[i] for i in pick) for c in evaluate(t))
        return along_task


def _defaults(name: str, payload: str):
    if name == "exp1":
        return dict(trajectory_kind="exp1", trajectory={}, plant=dict(m_load=0.0, load_model=payload),
                    controller=dict(feedforward=False), t_end=5.0)
    if name == "exp2-pick-place":
        return dict(trajectory_kind="exp2", trajectory={}, plant=dict(m_load=PICK_MASS, load_model=payload),
                    controller=dict(feedforward=True, payload_estimation=True, estimator_kind="iv",
                                    estimator_bandwidth=15.0), t_end=5.0, events=PICK_PLACE_EVENTS)
    if name in ("exp2", "exp2-integral", "exp2-estimation"):
        ctrl = dict(feedforward=True)
        if name == "exp2-integral":
            ctrl.update(integral=(False, False, True), K_I=(None, None, PAPER_K_I))
        if name == "exp2-estimation":       # online payload estimate instead of integral action
            ctrl.update(payload_estimation=True)
        return dict(trajectory_kind="exp2", trajectory={}, plant=dict(m_load=20.0, load_model=payload),
                    controller=ctrl, t_end=4.0)
    raise InvalidParameterError(f"unknown scenario {name!r}; choose one of {SCENARIOS}")


SENSOR_FIELDS = ("noise_seed", "q_noise", "qd_noise", "q_resolution", "qd_resolution")   # plant, not arm
# the settings of a run that are no FMU's variables (``--set NAME=VALUE`` without an instance)
RUN_SETTINGS = {
    "t_end": "end time, s",
    "h": "communication step, s",
    "substeps": "plant integration steps per communication step (the plant FMU's substeps)",
    "integrator": "the plant's integrator: rk4 or solve_ivp (direct master)",
    "elbow": "the arm's branch of the inverse kinematics at start: up or down",
    "controller": f"the controller unit: {', '.join(CONTROLLERS)}",
}
_TRAJECTORY_GROUP = {"exp1": "square", "exp2": "lift"}


def _variables(entries, prefix: str = ""):
    """``(FMU name, Param, configuration key)`` of each variable of a table's ``entries``: the key is the field's
    name under the FMU prefix with the FMU index (``estimator`` -> ``estimator_kind``, ``nominal.I2[1]`` ->
    ``nominal.I2[1]``, ``ct.kp[1]`` -> ``kp[1]``)."""
    for e in entries:
        if isinstance(e, Nested):
            yield from _variables([x for x in e.table.entries if x.field not in e.shared], prefix + e.prefix)
        else:
            for i, fmi in enumerate(e.fmi_names(prefix), start=1):
                yield fmi, e, prefix + e.field + (f"[{i}]" if e.size > 1 else "")


def _units(name: str, controller: str) -> dict:
    """``{instance: {FMU variable: (Param, configuration key or None)}}``: the parameters of the FMUs of the
    scenario ``name`` with the run setting ``controller`` (None: a joint controller's gain of the other law)."""
    if name in ARM_SCENARIOS:
        d = load_description(ARM_SCENARIOS[name])
        entries = {"plant": chain_plant_table(d).entries, "controller": described_controller_table(d).entries,
                   "trajectory": TRAJECTORY_TABLE.entries}
    elif controller in ("joint-pid", "computed-torque"):
        law = "pid" if controller == "joint-pid" else "computed-torque"
        entries = {"plant": PLANT_TABLE.entries, "controller": JOINT_CONTROLLER_TABLE.entries + GAIN_PARAMS[law],
                   "trajectory": TRAJECTORY_TABLE.entries}
    else:
        entries = {"plant": PLANT_TABLE.entries, "controller": CONTROLLER_TABLE.entries,
                   "trajectory": TRAJECTORY_TABLE.entries}
    units = {inst: {fmi: (p, key) for fmi, p, key in _variables(es)} for inst, es in entries.items()}
    if controller in ("joint-pid", "computed-torque"):      # the other law's gains: no effect (0 only)
        law = "pid" if controller == "joint-pid" else "computed-torque"
        units["controller"].update({fmi: (p, None) for other, ps in GAIN_PARAMS.items() if other != law
                                    for fmi, p, _ in _variables(ps)})
    return units


def _unknown(key: str, inst: str, var: str, known: dict, scenario: str, group: str) -> str:
    """Why ``key`` (``inst.var``) is no parameter of the scenario's unit ``inst``, naming the FMU variable to use
    where there is one."""
    base, bracket, _ = var.partition("[")
    size = sum(1 for k in known if k.startswith(f"{base}["))
    if size and not bracket:
        return f"{key} is a vector: set {key}[1..{size}]"
    if size and re.fullmatch(r"\[(0|[1-9]\d*)\]", var[len(base):]):
        return f"index {var[len(base):]} of {inst}.{base} is out of range 1..{size}"
    if bracket and base in known:
        return f"{inst}.{base} is not a vector: set {inst}.{base} without an index"
    if inst == "trajectory":
        for g in (group, *(x for x in _TRAJECTORY_GROUP.values() if x != group)):
            if f"{g}.{var}" in known:
                mine = f"; scenario {scenario} follows trajectory.{group}.*" if g != group else ""
                return f"unknown parameter {key!r}: the FMU variable is trajectory.{g}.{var}{mine}"
    fmi = next((f for f, (_, k) in known.items() if k is not None and k.partition("[")[0] == base and f != k), None)
    if fmi is not None:
        return f"unknown parameter {key!r}: the FMU variable is {inst}.{fmi.partition('[')[0]}{var[len(base):]}"
    arm = ARM_SCENARIOS.get(scenario, "paper")
    return f"unknown parameter {key!r}; the {arm} arm's {inst} has: {', '.join(known)}"


def fmu_overrides(name: str, overrides: dict | None) -> tuple[dict, dict]:
    """The ``--set`` names of the scenario ``name`` checked: ``(run settings, {instance: {FMU variable: value}})``.

    The names are the FMUs' variables, ``INSTANCE.VARIABLE`` (``plant.m_load``, ``controller.estimator``,
    ``controller.nominal.m3``, ``trajectory.lift.accel``, ``plant.substeps``; a vector's ``NAME[i]``, or its
    ``NAME`` with a sequence of all its values), and the run settings without an instance (:data:`RUN_SETTINGS`;
    ``substeps`` is ``plant.substeps``).

    Raises :class:`InvalidParameterError` naming a name no unit of the scenario declares (and the FMU variable to
    use where the name is the configuration's, e.g. ``trajectory.accel``, ``controller.estimator_kind``), a
    trajectory variable of the other scenario's trajectory, and a run setting the scenario's arm has not.
    """
    if name not in SCENARIOS:
        raise InvalidParameterError(f"unknown scenario {name!r}; choose one of {SCENARIOS}")
    overrides = dict(overrides or {})
    arm = ARM_SCENARIOS.get(name)
    kind = overrides.get("controller", "task-space")
    if kind not in CONTROLLERS:
        raise InvalidParameterError(f"controller must be one of {CONTROLLERS}, got {kind!r}")
    if arm is not None and kind != "task-space":
        raise InvalidParameterError(f"controller={kind}: the {arm} arm has the task-space controller only")
    units = _units(name, kind)
    group = "lift" if arm is not None else _TRAJECTORY_GROUP[_defaults(name, "mass")["trajectory_kind"]]
    run, values = {}, {inst: {} for inst in units}
    for key, value in overrides.items():
        inst, dot, var = key.partition(".")
        if not dot:
            if key not in RUN_SETTINGS:
                raise InvalidParameterError(f"unknown run setting {key!r}; known: {sorted(RUN_SETTINGS)} (FMU "
                                            f"variables are INSTANCE.NAME)")
            if key == "elbow" and arm is not None:
                n = load_description(arm).n
                raise InvalidParameterError(f"elbow: the {arm} arm starts at plant.q0 (set plant.q0[1..{n}])")
            if key != "substeps":
                run[key] = value
                continue
            inst, var = "plant", "substeps"          # the plant FMU's variable
        if inst not in units:
            raise InvalidParameterError(f"unknown parameter {key!r}: no unit {inst!r} (units: {', '.join(units)})")
        known = units[inst]
        if var not in known:
            size = sum(1 for k in known if k.startswith(f"{var}["))
            if not (size and isinstance(value, (tuple, list)) and len(value) == size):
                raise InvalidParameterError(_unknown(key, inst, var, known, name, group))
            items = {f"{var}[{i}]": v for i, v in enumerate(value, start=1)}      # a vector given whole
        else:
            items = {var: value}
        if inst == "trajectory":
            head = var.partition(".")[0]
            if var == "scenario":
                raise InvalidParameterError(f"{key}: scenario {name} follows trajectory.{group}.*, choose another "
                                            f"scenario instead")
            if head != group:
                raise InvalidParameterError(f"{key}: scenario {name} follows trajectory.{group}.*, not "
                                            f"trajectory.{head}.*")
        if inst == "controller" and var == "law":
            raise InvalidParameterError(f"{key}: the law follows the run setting controller= (joint-pid, "
                                        f"computed-torque)")
        for v in items:
            if v in values[inst]:
                raise InvalidParameterError(f"{inst}.{v} is given twice"
                                            + (" (substeps is plant.substeps)" if v == "substeps" else ""))
        values[inst].update(items)
    return run, values


def _configuration_names(name: str, run: dict, values: dict) -> dict:
    """The checked FMU values of :func:`fmu_overrides` as the configuration's fields, for the paper arm's
    scenario ``name``: ``controller.estimator`` -> ``controller.estimator_kind``, ``trajectory.lift.accel`` ->
    ``trajectory.accel``, ``plant.substeps`` -> ``substeps``; a value that stands for None (``K_I[i] = 0``: the
    rule) or for +inf (``dv_max[i] = 0``) as that."""
    units = _units(name, run.get("controller", "task-space"))
    out = dict(run)
    for inst, given in values.items():
        for var, value in given.items():
            param, key = units[inst][var]
            if key is None:                 # a joint controller's gain of the other law
                if value not in (0.0, None):
                    used = ("ct." if run["controller"] == "computed-torque" else "") + var.rpartition(".")[2]
                    raise InvalidParameterError(f"controller.{var} = {value!r} has no effect with controller="
                                                f"{run['controller']} (it uses controller.{used})")
                continue
            if value is not None and not isinstance(value, (bool, str)):
                if param.sentinel is not None and value == param.sentinel:
                    value = None
                elif param.infinity is not None and value == param.infinity:
                    value = math.inf
            if inst == "plant" and key == "substeps":
                out["substeps"] = value
            elif inst == "trajectory":
                out[f"trajectory.{key.partition('.')[2]}"] = value
            else:
                out[f"{inst}.{key}"] = value
    return out


# INSTANCE.NAME[i]: an index of any number of digits, 1 and up without a leading zero (its range is the vector's)
_NAME = re.compile(r"^(?:(plant|controller|trajectory)\.)?(nominal\.)?([A-Za-z_][A-Za-z0-9_]*)(?:\[(0|[1-9]\d*)\])?$")


def parse_name(key: str) -> tuple:
    """``INSTANCE.[nominal.]NAME[i]`` -> ``(instance or None, "nominal." or None, NAME, i or None)``; the index
    ``i`` (an int) has any number of digits (its range is checked against the vector it sets).

    Raises :class:`InvalidParameterError` for a name of another form (an index 0 or with a leading zero too)."""
    m = _NAME.match(key)
    if not m:
        raise InvalidParameterError(f"cannot parse parameter name {key!r} (expected INSTANCE.NAME[i])")
    inst, nominal, field, index = m.groups()
    return inst, nominal, field, None if index is None else int(index)


def _assign(target: dict, field: str, index, value, where: str, known, current):
    if field not in known:
        raise InvalidParameterError(f"unknown parameter '{where}{field}'; known: {sorted(known)}")
    if index is None:
        target[field] = value
        return
    base, default = target.get(field, current(field)), current(field)
    if not isinstance(default, (tuple, list)):
        raise InvalidParameterError(f"{where}{field} is not a vector: set {where}{field} without an index")
    # a vector set whole to one value before: that value in each of its entries (as many as its default's)
    base = list(base if isinstance(base, (tuple, list)) else [base] * len(default))
    i = int(index)
    if not 1 <= i <= len(base):
        raise InvalidParameterError(f"index [{i}] of {where}{field} is out of range 1..{len(base)}")
    base[i - 1] = value
    target[field] = tuple(base)


def _number(name, v, finite: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (finite and not math.isfinite(v)):
        raise InvalidParameterError(f"{name} must be a {'finite ' if finite else ''}number, got {v!r}")
    return float(v)


def build_scenario(name: str, payload: str = "mass", overrides: dict | None = None) -> Scenario:
    """The scenario ``name`` (one of :data:`SCENARIOS`) with ``overrides`` applied.

    Parameters
    ----------
    payload : {"mass", "weight"}
        How the plant models the 20 kg load of experiment 2.
    overrides : dict
        The FMUs' variables by their names and the run settings, as ``--set`` takes them
        (:func:`fmu_overrides`): ``{"plant.m_load": 10.0, "controller.K_I[3]": -141.0,
        "trajectory.lift.accel": 0.4, "h": 5e-4, ...}``; a described arm's scenario (:data:`ARM_SCENARIOS`):
        :func:`described_lift`.
    """
    if name in ARM_SCENARIOS:
        return described_lift(ARM_SCENARIOS[name], payload, overrides, name)
    return _paper_scenario(name, payload, _configuration_names(name, *fmu_overrides(name, overrides)))


def _paper_scenario(name: str, payload: str, overrides: dict) -> Scenario:
    """The paper arm's scenario ``name`` with ``overrides`` by the configurations' field names
    (:func:`_configuration_names`: ``controller.estimator_kind``, ``trajectory.accel``, ``substeps``)."""
    d = _defaults(name, payload)
    plant_kw, ctrl_kw, nominal_kw, traj_kw = dict(d["plant"]), dict(d["controller"]), {}, dict(d["trajectory"])
    run = dict(t_end=d["t_end"])
    plant_extra = {}
    sensor_kw = {}
    traj_cls_fields = {f.name for f in fields(type(make_trajectory(d["trajectory_kind"])))}
    arm_fields = {f.name for f in fields(ArmParams)}
    kind = (overrides or {}).get("controller", "task-space")
    if kind not in CONTROLLERS:
        raise InvalidParameterError(f"controller must be one of {CONTROLLERS}, got {kind!r}")
    ctrl_cls = JointControllerConfig if kind in ("joint-pid", "computed-torque") else ControllerConfig
    if kind == "task-space-estimation":
        ctrl_kw = dict(feedforward=ctrl_kw.get("feedforward", True), payload_estimation=True)
    if ctrl_cls is JointControllerConfig:
        # the joint baselines: the PID always integrates (it has no model of gravity);
        # computed torque integrates where the scenario's task-space controller does
        ctrl_kw = dict(law="pid" if kind == "joint-pid" else "computed-torque",
                       feedforward=ctrl_kw.get("feedforward", True),
                       integral=(kind == "joint-pid" or name == "exp2-integral",) * ArmEquations.n)
    ctrl_fields = {f.name for f in fields(ctrl_cls)} - {"nominal"}
    defaults_ctrl = ctrl_cls()
    run_fields = {"h", "t_end", "substeps", "integrator", "elbow", "controller"}
    defaults_arm = ArmParams()
    n = ArmEquations.n              # the arm's joints: q0, qd0 have n entries
    traj_default = make_trajectory(d["trajectory_kind"])
    for key, value in (overrides or {}).items():
        inst, nominal, field, index = parse_name(key)
        if inst == "plant" and not nominal:
            if field in ("q0", "qd0"):
                if index is None:
                    raise InvalidParameterError(f"plant.{field} is a vector: set plant.{field}[1..{n}]")
                _number(f"plant.{field}[{index}]", value, finite=True)
                _assign(plant_extra, field, index, value, "plant.", {"q0", "qd0"},
                        lambda f: (None,) * n if f == "q0" else (0.0,) * n)
            elif field in SENSOR_FIELDS and index is None:
                sensor_kw[field] = value
            else:
                _assign(plant_kw, field, index, value, "plant.", arm_fields, lambda f: getattr(defaults_arm, f))
        elif inst == "controller" and nominal:
            _assign(nominal_kw, field, index, value, "controller.nominal.", arm_fields,
                    lambda f: getattr(defaults_arm, f))
        elif inst == "controller":
            _assign(ctrl_kw, field, index, value, "controller.", ctrl_fields, lambda f: getattr(defaults_ctrl, f))
        elif inst == "trajectory" and not nominal:
            _assign(traj_kw, field, index, value, "trajectory.", traj_cls_fields,
                    lambda f: getattr(traj_default, f))
        elif inst is None and not nominal:
            _assign(run, field, index, value, "", run_fields, lambda f: None)
        else:
            raise InvalidParameterError(f"cannot parse parameter name {key!r} (expected INSTANCE.NAME[i])")
    plant = ArmParams(**plant_kw)
    elbow = run.pop("elbow", "up")
    run.pop("controller", None)
    if ctrl_cls is JointControllerConfig:
        ctrl_kw.setdefault("elbow", elbow)      # the joint reference on the branch the arm starts on
    ctrl = ctrl_cls(**ctrl_kw, nominal=ArmParams(**nominal_kw))
    traj = make_trajectory(d["trajectory_kind"], **traj_kw)
    p0, v0, _ = traj.evaluate(0.0)
    q0_ik = tuple(float(v) for v in plant.model().inverse_kinematics(p0, elbow=elbow))
    q0 = plant_extra.get("q0", q0_ik)
    q0 = tuple(ik if v is None else v for v, ik in zip(q0, q0_ik))     # not given: from the IK
    qd0 = plant_extra.get("qd0", (0.0,) * n)
    sc = Scenario(name=name, trajectory_kind=d["trajectory_kind"], trajectory=traj, plant=plant,
                  controller=ctrl, q0=q0, qd0=tuple(float(v) for v in qd0), elbow=elbow,
                  t_end=_number("t_end", run.get("t_end")), h=_number("h", run.get("h", 1e-3)),
                  integrator=run.get("integrator", "rk4"), events=tuple(d.get("events", ())))
    substeps = SUBSTEPS.check("substeps", run.get("substeps", 1))       # the plant FMU's bounds
    sensor = PlantConfig(**sensor_kw).sensor()           # checks the values
    return _checked(replace(sc, substeps=int(substeps), sensor=sensor))


def _checked(sc: Scenario) -> Scenario:
    """``sc`` if its run settings can be run (InvalidParameterError naming the one that cannot)."""
    if not (sc.h > 0 and math.isfinite(sc.h)):
        raise InvalidParameterError(f"h must be > 0 and finite, got {sc.h!r}")
    if not (sc.t_end > 0 and math.isfinite(sc.t_end)):
        raise InvalidParameterError(f"t_end must be > 0 and finite, got {sc.t_end!r}")
    if not sc.t_end / sc.h <= MAX_STEPS:
        raise InvalidParameterError(f"t_end / h = {sc.t_end!r} / {sc.h!r} = {sc.t_end / sc.h:.3g} steps: at most "
                                    f"{MAX_STEPS:.0e} steps in a run")
    if abs(sc.n_steps * sc.h - sc.t_end) > 1e-9 * sc.t_end:
        raise InvalidParameterError(f"t_end = {sc.t_end!r} is not a whole number of steps h = {sc.h!r}")
    if sc.integrator not in INTEGRATORS:
        raise InvalidParameterError(f"integrator must be one of {INTEGRATORS}, got {sc.integrator!r}")
    return sc


def _codes(table: ParameterTable, values: dict, where: str, prefix: str = "") -> None:
    """The selections of ``values`` given by label (``load_model = "weight"``) as the FMU's Integer codes."""
    for e in table.entries:
        if isinstance(e, Nested):
            _codes(e.table, values, where, prefix + e.prefix)
        elif e.choices:
            for name in e.fmi_names(prefix):
                if isinstance(values.get(name), str):
                    try:
                        values[name] = e.code(values[name])
                    except ValueError as exc:
                        raise InvalidParameterError(f"{where}{name}: {exc}") from None


def lift_start(arm: str) -> dict:
    """The trajectory FMU's start values of the arm described by ``fmu_plant/arms/<arm>.toml``: ``<arm>-lift``'s
    lift (:data:`LIFT`) from the tip of the description's start pose (``[start] q0``), as FMI values."""
    d = load_description(arm)
    tip = d.model().tip_position(d.start)
    values = {"scenario": "exp2", **LIFT, **{f"lift.{a}0": float(v) for a, v in zip(d.task, tip)}}
    _codes(TRAJECTORY_TABLE, values, "trajectory.")
    return values


def described_lift(arm: str, payload: str | None = "mass", overrides: dict | None = None,
                   name: str | None = None) -> Scenario:
    """The scenario ``<arm>-lift`` of the arm described by ``fmu_plant/arms/<arm>.toml``: the lift of experiment 2
    adapted to the arm, through the arm's plant, task-space controller and trajectory.

    The defaults: the plant at the description's start pose (``[start] q0``; planar2: ``(-0.2, 1.6)``, the tip
    at (0.575, 0.393) m), at rest, with the description's payload; the trajectory's
    ``lift`` (:data:`LIFT`: 0.18 m up in 0.8 s from ``t = 0.2 s``) starting at the tip of the plant's ``q0``
    (unless ``trajectory.lift.x0`` ... are set); the task-space controller with integral action on every axis
    (gains by the rule), its nominal model the description (payload included; ``controller.nominal.m_load = 0``:
    a payload the model does not know, which the integral action takes up); ``t_end = 2 s``.

    Parameters
    ----------
    payload : {"mass", "weight"} or None
        The plant's ``load_model`` (None: the description's).
    overrides : dict
        The FMUs' variables by their names, ``INSTANCE.NAME`` (``plant.m_load``, ``plant.q0[2]``,
        ``controller.dx_max[1]``, ``trajectory.lift.accel``; ``plant.substeps`` is also the run setting
        ``substeps``), and the run settings ``t_end``, ``h``, ``substeps``, ``integrator``, ``controller``
        (``task-space`` only), checked by :func:`fmu_overrides`.

    Raises
    ------
    InvalidParameterError
        A name no unit declares (naming it and the unit's names), a value out of its bounds, a run setting the
        arm has not (``elbow``: the start is ``plant.q0``; another controller).
    """
    d = load_description(arm)
    tables = {"plant": chain_plant_table(d), "controller": described_controller_table(d),
              "trajectory": TRAJECTORY_TABLE}
    values = {inst: table.values() for inst, table in tables.items()}
    if payload is not None:
        values["plant"]["load_model"] = payload
    values["controller"].update({f"integral[{i}]": True for i in range(1, d.m + 1)})
    values["trajectory"].update({"scenario": "exp2", **LIFT})
    run = {"t_end": LIFT_T_END, "h": 1e-3, "integrator": "rk4"}
    given_run, given = fmu_overrides(name or f"{arm}-lift", overrides)
    run.update({k: v for k, v in given_run.items() if k != "controller"})
    for inst, items in given.items():
        values[inst].update(items)
    given = {f"{inst}.{var}" for inst, items in given.items() for var in items}
    configs = {}
    for inst, table in tables.items():
        _codes(table, values[inst], f"{inst}.")
        try:
            configs[inst] = table.config(values[inst])
        except InvalidParameterError as exc:
            raise InvalidParameterError(f"{inst}: {exc}") from None
    plant = configs["plant"]
    chain = plant.arm.description()
    tip = chain.model().tip_position(plant.q0)
    start = {f"lift.{a}0": float(v) for a, v in zip(chain.task, tip) if f"trajectory.lift.{a}0" not in given}
    if start:                           # the lift starts at the tip of the plant's start pose
        configs["trajectory"] = TRAJECTORY_TABLE.config({**values["trajectory"], **start})
    # the branch of the inverse kinematics the arm starts on (two links: up is q2 < 0)
    elbow = "down" if d.n == 2 and plant.q0[1] > 0 else "up"
    sc = Scenario(name=name or f"{arm}-lift", trajectory_kind="exp2", trajectory=configs["trajectory"].lift,
                  plant=chain, controller=configs["controller"].controller, q0=plant.q0, qd0=plant.qd0, elbow=elbow,
                  t_end=_number("t_end", run["t_end"]), h=_number("h", run["h"]), substeps=plant.substeps,
                  integrator=run["integrator"], sensor=plant.sensor())
    return _checked(sc)
