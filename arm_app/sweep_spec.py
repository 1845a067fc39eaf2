"""A sweep as data: the spec (TOML or Python) of a scenario of the paper's arm or of an arm described as data
(``<arm>-lift``), its cases (grids times seeded samples, every parameter an ``INSTANCE.NAME`` that ``--set``
accepts; ``docs/sweeps.md``), its result and trace columns (the scenario's arm's), and the command that re-runs
one case.

May import: :mod:`fmu_plant.arm` (its errors), :mod:`arm_app.wiring`, :mod:`arm_app.scenarios`,
:mod:`arm_app.sweep_metrics`.
"""
from __future__ import annotations

import functools
import itertools
import math
import shlex
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fmu_plant.arm import InvalidParameterError, SingularPoseError, UnreachablePoseError

from .wiring import COLUMNS, columns, declared_variables
from .scenarios import ARM_SCENARIOS, SCENARIOS, build_scenario
from .sweep_metrics import COLUMNS_OF, METRICS, arm_sizes, metric_columns

__all__ = [
    "BACKEND_NAMES",
    "KINDS",
    "Case",
    "Parameter",
    "SpecError",
    "SweepSpec",
    "TraceSpec",
    "check_spec",
    "expand_cases",
    "load_spec",
    "rerun_command",
    "reserved_names",
    "result_columns",
    "traced_columns",
    "sample_values",
    "spec_from_dict",
]

KINDS = ("grid", "uniform", "normal", "log-uniform")
BACKEND_NAMES = ("batched", "direct", "fmu")
BOOKKEEPING = ("case", "sample", "seed", "failed", "reason", "time")     # columns of every sweep's files
RESERVED = BOOKKEEPING + tuple(c for cs in COLUMNS_OF.values() for c in cs)   # the paper arm's: reserved_names()
SWAPPABLE = ("plant", "controller", "trajectory")


class SpecError(InvalidParameterError):
    """A sweep spec that cannot run; the message names the offending key."""


@dataclass(frozen=True)
class Parameter:
    """One varied parameter.

    Attributes
    ----------
    name : str
        An ``INSTANCE.NAME`` accepted by ``--set``, or the name of a factor with ``scale``.
    kind : {"grid", "uniform", "normal", "log-uniform"}
    values : tuple
        ``grid``: the values; ``uniform``/``log-uniform``: ``(low, high)``; ``normal``: ``(mean, std)``.
    scale : tuple of (str, float)
        ``(NAME, value_at_0)`` pairs: the case sets ``NAME = value_at_0 * (1 + x)``.
    sets : tuple of (str, tuple of (str, value))
        ``(label, ((NAME, value), ...))`` for each label of a grid of labels: the case at label ``x``
        sets every ``NAME = value`` listed under ``x``.
    """

    name: str
    kind: str
    values: tuple
    scale: tuple = ()
    sets: tuple = ()

    @property
    def sampled(self) -> bool:
        return self.kind != "grid"

    def overrides(self, x) -> dict:
        """The ``--set`` overrides this parameter makes at value ``x``."""
        if self.sets:
            return dict(dict(self.sets)[x])
        if not self.scale:
            return {self.name: x}
        return {name: base * (1.0 + x) for name, base in self.scale}


def reserved_names(arm: str | None = None) -> tuple:
    """The names a varied parameter may not take: the columns of the results of a sweep of ``arm`` (None: the
    paper's arm; :data:`RESERVED`)."""
    return BOOKKEEPING + tuple(c for cs in metric_columns(arm).values() for c in cs)


@functools.cache
def result_columns(arm: str | None = None) -> tuple:
    """The columns of a run of ``arm``'s loop (None: the paper's, :data:`arm_app.wiring.COLUMNS`), from its units'
    declared variables: what ``[traces] columns`` may name (besides ``time``)."""
    return COLUMNS if arm is None else columns(declared_variables(arm))


def traced_columns(arm: str | None = None) -> tuple:
    """The columns traced by default: the tip, its reference and the torque, every element ``arm``'s run records
    (the paper's arm: :data:`TRACED`)."""
    return tuple(c for c in result_columns(arm)
                 if c.partition("[")[0] in ("plant.p", "trajectory.p_ref", "controller.tau"))


TRACED = traced_columns()


@dataclass(frozen=True)
class TraceSpec:
    """Decimated traces: every ``every``-th sample of ``columns`` (result columns, ``time`` always)."""

    every: int = 100
    columns: tuple = TRACED


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep runs (see the module docstring and ``docs/sweeps.md``).

    Attributes
    ----------
    scenario : str
        One of :data:`arm_app.scenarios.SCENARIOS`: the paper arm's (``exp1``, ``exp2``, ``exp2-integral``, ...)
        or a described arm's ``<arm>-lift`` (``planar2-lift``).
    parameters : tuple of Parameter
    payload : {"mass", "weight"}
    fixed : tuple of (str, value)
        ``--set`` overrides of every case; ``INSTANCE.fmu`` swaps a unit (``fmu`` backend).
    samples : int
        Draws of the sampled parameters (1 without any).
    seed : int
        Seed of the sweep; sample ``s`` uses ``SeedSequence([seed, s])``.
    backend : {"batched", "direct", "fmu"}
    metrics : tuple of str
        Groups of :func:`arm_app.sweep_metrics.metric_columns` (their columns are the scenario's arm's:
        :attr:`columns_of`); ``failed`` and ``reason`` are always recorded.
    settle_band, settle_from : float
        Band of ``||p - p_ref||`` (m) and start (s) of the settling window.
    traces : TraceSpec or None
        Its columns among :func:`result_columns` of the scenario's arm.
    cases_per_file : int
        Finished cases per Parquet file (the unit of what a crash can lose).
    """

    scenario: str
    parameters: tuple
    payload: str = "mass"
    fixed: tuple = ()
    samples: int = 1
    seed: int = 0
    backend: str = "batched"
    metrics: tuple = METRICS
    settle_band: float = 2e-3
    settle_from: float = 0.0
    traces: TraceSpec | None = None
    cases_per_file: int = 50

    @property
    def arm(self) -> str | None:
        """The described arm the scenario runs (``fmu_plant/arms/<arm>.toml``), None: the paper's arm."""
        return ARM_SCENARIOS.get(self.scenario)

    @property
    def axes(self) -> tuple:
        """The task axes of the arm's tip (x, y, z; planar2: x, z): one metric column each."""
        return arm_sizes(self.arm)[0]

    @property
    def columns_of(self) -> dict:
        """Metric group -> its result columns for the scenario's arm (:func:`arm_app.sweep_metrics.metric_columns`)."""
        return metric_columns(self.arm)

    @property
    def grid(self) -> tuple:
        return tuple(p for p in self.parameters if not p.sampled)

    @property
    def sampled(self) -> tuple:
        return tuple(p for p in self.parameters if p.sampled)

    @property
    def n_cases(self) -> int:
        return math.prod(len(p.values) for p in self.grid) * self.samples

    @property
    def scenario_overrides(self) -> dict:
        """The fixed overrides without the unit swaps."""
        return {k: v for k, v in self.fixed if k not in self.swaps}

    @property
    def swaps(self) -> dict:
        """``INSTANCE.fmu`` entries of ``fixed``: instance -> FMU file."""
        return {k: v for k, v in self.fixed if k.endswith(".fmu") and k.split(".")[0] in SWAPPABLE}


@dataclass(frozen=True)
class Case:
    """One case of a sweep.

    Attributes
    ----------
    index : int
        Position in :func:`expand_cases` (``grid_point * samples + sample``).
    sample : int
    seed : int or None
        The sample's seed (``None`` when nothing is sampled).
    values : tuple of (str, value)
        Each varied parameter's value.
    overrides : tuple of (str, value)
        Everything handed to ``build_scenario`` (fixed and varied), i.e. the ``--set`` of a re-run.
    """

    index: int
    sample: int
    seed: int | None
    values: tuple
    overrides: tuple = field(repr=False)


def _where(key: str) -> str:
    return f"vary.{key!r}" if "." in key or "[" in key else f"vary.{key}"


def _number(key, v, what="a number") -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise SpecError(f"{key} must be {what}, got {v!r}")
    return float(v)


def _value(key, v):
    if isinstance(v, (bool, str)):
        return v
    return _number(key, v, "a number, a string or a boolean")


def _parameter(name: str, table, reserved: tuple = RESERVED) -> Parameter:
    where = _where(name)
    if not isinstance(table, dict):
        raise SpecError(f"{where} must be a table with one of {KINDS}, got {table!r}")
    unknown = set(table) - set(KINDS) - {"scale", "sets"}
    if unknown:
        raise SpecError(f"{where}: unknown key(s) {sorted(unknown)}; known: {list(KINDS) + ['scale', 'sets']}")
    kinds = [k for k in KINDS if k in table]
    if len(kinds) != 1:
        raise SpecError(f"{where} needs exactly one of {KINDS}, got {kinds or 'none'}")
    kind, raw = kinds[0], table[kinds[0]]
    if not isinstance(raw, list) or not raw:
        raise SpecError(f"{where}.{kind} must be a non-empty list, got {raw!r}")
    if kind == "grid":
        values = tuple(_value(f"{where}.grid", v) for v in raw)
        if len({type(v) for v in values}) != 1:
            raise SpecError(f"{where}.grid mixes types: {raw!r}")
    else:
        if len(raw) != 2:
            raise SpecError(f"{where}.{kind} must be [{'mean, std' if kind == 'normal' else 'low, high'}], "
                            f"got {raw!r}")
        a, b = (_number(f"{where}.{kind}", v) for v in raw)
        if kind == "normal" and b < 0:
            raise SpecError(f"{where}.normal: std must be >= 0, got {b!r}")
        if kind != "normal" and not a <= b:
            raise SpecError(f"{where}.{kind}: low must be <= high, got {raw!r}")
        if kind == "log-uniform" and a <= 0:
            raise SpecError(f"{where}.log-uniform: low must be > 0, got {a!r}")
        values = (a, b)
    scale = table.get("scale", {})
    if not isinstance(scale, dict):
        raise SpecError(f"{where}.scale must be a table NAME = value at 0, got {scale!r}")
    if scale and "sets" in table:
        raise SpecError(f"{where}: give scale or sets, not both")
    if scale and not all(isinstance(v, float) for v in values):
        raise SpecError(f"{where}: a scaled factor takes numbers, got {values!r}")
    pairs = tuple((k, _number(f"{where}.scale.{k!r}", v)) for k, v in scale.items())
    sets = _sets(where, kind, values, table.get("sets"))
    if name in reserved:
        raise SpecError(f"{where}: {name!r} is a result column; choose another name")
    return Parameter(name, kind, values, pairs, sets)


def _sets(where: str, kind: str, values: tuple, table) -> tuple:
    """The ``sets`` of a grid of labels, checked: one table ``NAME = value`` per label (empty: the label changes
    nothing, a baseline), no other."""
    if table is None:
        return ()
    if kind != "grid" or not all(isinstance(v, str) for v in values):
        raise SpecError(f"{where}: sets needs a grid of labels (strings), got {kind} {list(values)!r}")
    if not isinstance(table, dict):
        raise SpecError(f"{where}.sets must be a table LABEL = {{ NAME = value, ... }}, got {table!r}")
    missing, extra = [v for v in values if v not in table], [k for k in table if k not in values]
    if missing or extra:
        raise SpecError(f"{where}.sets: labels {missing} have no table, tables {extra} no label in the grid")
    if len(set(values)) != len(values):
        raise SpecError(f"{where}.grid: a label appears twice in {list(values)!r}")
    out = []
    for label in values:
        entry = table[label]
        if not isinstance(entry, dict):
            raise SpecError(f"{where}.sets.{label!r} must be a table NAME = value, got {entry!r}")
        out.append((label, tuple((k, _value(f"{where}.sets.{label!r}.{k!r}", v)) for k, v in entry.items())))
    return tuple(out)


MAX_CASES = 10**6      # cases of one sweep (each is a simulation; a larger study is several specs)
_TOP = ("scenario", "payload", "backend", "samples", "seed", "metrics", "settle_band", "settle_from",
        "cases_per_file", "set", "vary", "traces")


def _positive_int(key, v) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        raise SpecError(f"{key} must be an integer >= 1, got {v!r}")
    return v


def spec_from_dict(d: dict) -> SweepSpec:
    """A :class:`SweepSpec` from a parsed TOML document; :class:`SpecError` names the first bad key."""
    unknown = [k for k in d if k not in _TOP]
    if unknown:
        raise SpecError(f"unknown key(s) {unknown}; known: {list(_TOP)}")
    if d.get("scenario") not in SCENARIOS:
        raise SpecError(f"scenario must be one of {SCENARIOS}, got {d.get('scenario')!r}")
    arm = ARM_SCENARIOS.get(d["scenario"])
    if d.get("payload", "mass") not in ("mass", "weight"):
        raise SpecError(f"payload must be 'mass' or 'weight', got {d['payload']!r}")
    if d.get("backend", "batched") not in BACKEND_NAMES:
        raise SpecError(f"backend must be one of {BACKEND_NAMES}, got {d['backend']!r}")
    vary = d.get("vary", {})
    if not isinstance(vary, dict) or not vary:
        raise SpecError("vary must be a table with at least one parameter, e.g. [vary.\"plant.m_load\"]")
    params = tuple(_parameter(k, v, reserved_names(arm)) for k, v in vary.items())
    fixed = d.get("set", {})
    if not isinstance(fixed, dict):
        raise SpecError(f"set must be a table NAME = value, got {fixed!r}")
    fixed = tuple((k, _value(f"set.{k!r}", v)) for k, v in fixed.items())
    sampled = any(p.sampled for p in params)
    samples = _positive_int("samples", d.get("samples", 1))
    if samples > 1 and not sampled:
        raise SpecError(f"samples = {samples}, but no parameter is sampled (only grids)")
    seed = d.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SpecError(f"seed must be an integer >= 0, got {seed!r}")
    metrics = d.get("metrics", list(METRICS))
    if not isinstance(metrics, list) or not metrics or any(m not in METRICS for m in metrics):
        raise SpecError(f"metrics must be a non-empty list of {METRICS}, got {metrics!r}")
    traces = d.get("traces")
    if traces is not None:
        if not isinstance(traces, dict) or set(traces) - {"every", "columns"}:
            raise SpecError(f"traces must be a table with 'every' and 'columns', got {traces!r}")
        every = _positive_int("traces.every", traces.get("every", TraceSpec.every))
        cols = traces.get("columns", traced_columns(arm))
        if not isinstance(cols, list | tuple):
            raise SpecError(f"traces.columns must be a list of result columns, got {cols!r}")
        _check_traced(tuple(cols), arm)
        traces = TraceSpec(every, tuple(cols))
    spec = SweepSpec(scenario=d["scenario"], parameters=params, payload=d.get("payload", "mass"), fixed=fixed,
                     samples=samples, seed=seed, backend=d.get("backend", "batched"),
                     metrics=tuple(m for m in METRICS if m in metrics),
                     settle_band=_number("settle_band", d.get("settle_band", 2e-3)),
                     settle_from=_number("settle_from", d.get("settle_from", 0.0)), traces=traces,
                     cases_per_file=_positive_int("cases_per_file", d.get("cases_per_file", 50)))
    if spec.n_cases > MAX_CASES:            # refused before any case is expanded or run
        sizes = " x ".join(str(len(p.values)) for p in spec.grid) or "1"
        raise SpecError(f"the sweep has {spec.n_cases:.3g} cases ({sizes} grid points x {spec.samples} samples): "
                        f"at most {MAX_CASES:.0e}; split it into several specs")
    return check_spec(spec)


def load_spec(path) -> SweepSpec:
    """Read and check a TOML spec (``tomllib``)."""
    try:
        with Path(path).open("rb") as f:
            d = tomllib.load(f)
    except OSError as exc:
        raise SpecError(f"cannot read spec {path}: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise SpecError(f"spec {path} is not UTF-8 text (byte {exc.start}: {exc.reason})") from exc
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"spec {path} is not valid TOML: {exc}") from exc
    return spec_from_dict(d)


def _check_traced(cols: tuple, arm: str | None) -> None:
    known = result_columns(arm)[1:]
    bad = [c for c in cols if c not in known]
    if bad:
        raise SpecError(f"traces.columns: unknown column(s) {bad}; known: {list(known)}")


def _representative(p: Parameter) -> tuple:
    if p.kind == "grid":
        return p.values
    a, b = p.values
    return (a,) if p.kind == "normal" else ((a + b) / 2,) if p.kind == "uniform" else (math.sqrt(a * b),)


def _build(spec: SweepSpec, overrides: dict, where: str):
    try:
        return build_scenario(spec.scenario, spec.payload, overrides)
    except (InvalidParameterError, SingularPoseError, UnreachablePoseError) as exc:
        raise SpecError(f"{where}: {exc}") from exc


def check_spec(spec: SweepSpec) -> SweepSpec:
    """Build the scenario with the fixed overrides and with each grid value (a distribution at its centre).

    Every name is resolved by ``build_scenario`` itself, so a name that ``--set``
    rejects is rejected here, with the spec key that holds it; a varied parameter named as a result column and
    a trace column the scenario's arm does not record are refused too.
    """
    if spec.scenario not in SCENARIOS:
        raise SpecError(f"scenario must be one of {SCENARIOS}, got {spec.scenario!r}")
    clash = [p.name for p in spec.parameters if p.name in reserved_names(spec.arm)]
    if clash:
        raise SpecError(f"{_where(clash[0])}: {clash[0]!r} is a result column; choose another name")
    if spec.traces is not None:
        _check_traced(tuple(spec.traces.columns), spec.arm)
    if spec.backend != "fmu" and spec.swaps:
        raise SpecError(f"set: {sorted(spec.swaps)} swap(s) a unit, which needs backend = 'fmu'")
    for key, path in spec.swaps.items():
        if not isinstance(path, str) or not Path(path).is_file():
            raise SpecError(f"set.{key!r}: no FMU file {path!r}")
    sc = _build(spec, spec.scenario_overrides, "set")
    if not spec.settle_from <= sc.t_end:
        raise SpecError(f"settle_from = {spec.settle_from!r} is after the end of the run (t_end = {sc.t_end!r})")
    names = [p.name for p in spec.parameters]
    if len(set(names)) != len(names):
        raise SpecError(f"vary: a parameter appears twice in {names}")
    for p in spec.parameters:
        for x in _representative(p):
            _build(spec, {**spec.scenario_overrides, **p.overrides(x)}, _where(p.name))
    return spec


def sample_seed(spec: SweepSpec, sample: int) -> int:
    """The seed of sample ``sample``: the first word of ``SeedSequence([spec.seed, sample])``."""
    return int(np.random.SeedSequence([spec.seed, sample]).generate_state(1, np.uint64)[0])


def sample_values(spec: SweepSpec, seed: int) -> dict:
    """The sampled parameters' values for a sample's ``seed`` (drawn in the spec's order)."""
    rng = np.random.default_rng(seed)
    out = {}
    for p in spec.sampled:
        a, b = p.values
        if p.kind == "uniform":
            out[p.name] = float(rng.uniform(a, b))
        elif p.kind == "normal":
            out[p.name] = float(rng.normal(a, b))
        else:
            out[p.name] = float(math.exp(rng.uniform(math.log(a), math.log(b))))
    return out


def expand_cases(spec: SweepSpec) -> list[Case]:
    """Every case of the sweep, ``index = grid_point * samples + sample``."""
    seeds = [sample_seed(spec, s) if spec.sampled else None for s in range(spec.samples)]
    draws = [sample_values(spec, seed) if seed is not None else {} for seed in seeds]
    grid = spec.grid
    cases = []
    for g, point in enumerate(itertools.product(*(p.values for p in grid))):
        for s in range(spec.samples):
            values = {**dict(zip((p.name for p in grid), point)), **draws[s]}
            overrides = dict(spec.scenario_overrides)
            for p in spec.parameters:
                overrides.update(p.overrides(values[p.name]))
            cases.append(Case(g * spec.samples + s, s, seeds[s], tuple((p.name, values[p.name])
                                                                       for p in spec.parameters),
                              tuple(overrides.items())))
    return cases


def _text(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v) if isinstance(v, float) else str(v)


def rerun_command(spec: SweepSpec, case: Case, out: str = "results/case") -> str:
    """The command line that runs ``case`` alone: ``python -m cosim run SCENARIO --master ... --set ...``, the
    case's overrides by the names the spec gives them (the FMUs' variables and the run settings, as ``--set``
    takes them, for every arm)."""
    master = "fmpy" if spec.backend == "fmu" else "direct"
    sets = [f"{k}={_text(v)}" for k, v in case.overrides] + [f"{k}={v}" for k, v in spec.swaps.items()]
    words = ["python", "-m", "cosim", "run", spec.scenario, "--master", master, "--payload", spec.payload]
    for s in sets:
        words += ["--set", s]
    return shlex.join(words + ["--out", out])
