"""One source of truth for each parameter's bounds: the field's declaration (fmu_common.bounds) is what the FMU
declares (the parameter tables) and what the core checks, so both accept exactly the same values."""
import math

import pytest

from fmu_common.bounds import NON_NEGATIVE, POSITIVE, Bounds, bounded, check_fields
from fmu_common.errors import InvalidParameterError
from fmu_common.params import Param, ParameterTable
from fmu_controller.parameters import CONTROLLER_TABLE, GAIN_PARAMS, JOINT_CONTROLLER_TABLE
from fmu_plant.parameters import PLANT_TABLE
from fmu_trajectory.parameters import LIFT_TABLE, SQUARE_TABLE

TABLES = {"plant": PLANT_TABLE, "controller": CONTROLLER_TABLE, "joint": JOINT_CONTROLLER_TABLE,
          "square": SQUARE_TABLE, "lift": LIFT_TABLE}


def declared_accepts(var, v) -> bool:
    """What the model description (and the FMU's own check) accepts: FMI's bounds, the exclusive ones, infinity."""
    if var.kind is int:
        return v == int(v) and (var.min is None or v >= var.min) and (var.max is None or v <= var.max)
    if math.isnan(v) or (math.isinf(v) and not (var.allow_inf and v > 0)):
        return False
    if var.min is not None and (v < var.min or (var.min_exclusive and v == var.min)):
        return False
    return not (var.max is not None and (v > var.max or (var.max_exclusive and v == var.max)))


def candidates(var) -> list:
    out = {-1.0, 0.0, 1.0, 1e300, -math.inf, math.inf, math.nan}
    for b in (var.min, var.max):
        if b is not None:
            out |= {b, math.nextafter(b, -math.inf), math.nextafter(b, math.inf)}
    if var.kind is int:
        return sorted({int(b) + d for b in (var.min or 0, var.max or 0) for d in (-1, 0, 1)} | {0, 1})
    return sorted(out, key=lambda x: (math.isnan(x), x))


def cases():
    for tname, table in TABLES.items():
        for var in table.variables():
            if var.kind in (float, int) and not var.name.startswith("nominal."):
                for v in candidates(var):
                    yield pytest.param(tname, var, v, id=f"{tname}.{var.name}={v!r}")


@pytest.mark.parametrize("tname, var, v", list(cases()))
def test_the_core_accepts_exactly_what_the_fmu_declares(tname, var, v):
    table = TABLES[tname]
    values = dict(table.values())
    values[var.name] = v
    declared = declared_accepts(var, v)
    if math.isinf(v) and v > 0 and any(isinstance(p, Param) and p.infinity is not None and var.name in p.fmi_names()
                                       for p in table.entries):
        declared = True          # the configuration takes +inf itself too, what the FMI value (0) stands for
    try:
        table.config(values)
    except ValueError as exc:    # InvalidParameterError, or a selection's code out of range
        # refused: the declaration refuses it too, or a rule relating it to another parameter does (a centre
        # of mass beyond its link, an unstable integral gain, an estimate outside its bounds), never its own bound
        assert not declared or f"{var.name} must be " not in str(exc) and \
            f"{var.name.partition('[')[0]} must be " not in str(exc), (declared, str(exc))
        return
    assert declared, f"{var.name} = {v!r}: the core accepts what the FMU refuses"


def test_the_joint_gains_take_their_bounds_from_the_configuration():
    for params in GAIN_PARAMS.values():
        for p in params:
            assert (p.min, p.min_exclusive, p.size) == (0.0, False, 3)


def test_a_bound_declared_on_the_field_and_in_the_table_is_refused():
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class C:
        x: float = bounded(1.0, bounds=POSITIVE)
        y: tuple = bounded((0.0, 0.0, 0.0), bounds=NON_NEGATIVE, size=3)

    with pytest.raises(ValueError, match=r"Param 'x': min declared twice \(the field C\.x declares it\)"):
        ParameterTable(C, [Param("x", "m", "x", min=0.0)])
    t = ParameterTable(C, [Param("x", "m", "x"), Param("y", "m", "y")])
    assert [(v.name, v.min, v.min_exclusive) for v in t.variables()] == [
        ("x", 0.0, True), ("y[1]", 0.0, False), ("y[2]", 0.0, False), ("y[3]", 0.0, False)]


def test_a_stand_in_at_an_exclusive_bound_makes_the_fmi_bound_inclusive():
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class C:
        dv: float = bounded(math.inf, bounds=POSITIVE, allow_inf=True)

    (v,) = ParameterTable(C, [Param("dv", "m/s", "0: none", infinity=0.0)]).variables()
    assert (v.min, v.min_exclusive, v.allow_inf) == (0.0, False, False)


@pytest.mark.parametrize("bounds, value, match", [
    (POSITIVE, 0.0, r"^x must be > 0, got 0\.0$"),
    (POSITIVE, math.inf, r"^x must be > 0 and finite, got inf$"),
    (Bounds(min=0.0, min_exclusive=True, allow_inf=True), math.nan, r"^x must be > 0 \(inf allowed\), got nan$"),
    (Bounds(min=0.0, unit="rad/s", why="(0: the rule)"), -1, r"^x must be >= 0 rad/s \(0: the rule\), got -1\.0$"),
    (Bounds(min=0.0, max=1.0, min_exclusive=True, max_exclusive=True), 1.0, r"^x must be in \(0, 1\), got 1\.0$"),
    (Bounds(integer=True, min=1, max=1000), 2.5, r"^x must be an integer in \[1, 1000\], got 2\.5$"),
    (Bounds(integer=True, min=1, max=1000), True, r"^x must be an integer in \[1, 1000\], got True$"),
    (Bounds(), "a", r"^x must be a real number, got 'a'$"),
    (Bounds(), math.nan, r"^x must be finite, got nan$"),
])
def test_messages_name_the_field_the_condition_and_the_value(bounds, value, match):
    with pytest.raises(InvalidParameterError, match=match):
        bounds.check("x", value)


def test_check_fields_converts_names_entries_and_broadcasts_a_number():
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class C:
        v: tuple = bounded((1, 2, 3), bounds=POSITIVE, size=3)
        n: int = bounded(2.0, integer=True, min=1)

        def __post_init__(self):
            check_fields(self)

    c = C()
    assert c.v == (1.0, 2.0, 3.0) and type(c.v[0]) is float and c.n == 2 and type(c.n) is int
    assert C(v=0.5).v == (0.5, 0.5, 0.5)
    with pytest.raises(InvalidParameterError, match=r"^v\[2\] must be > 0, got -1\.0$"):
        C(v=(1.0, -1.0, 1.0))
    with pytest.raises(InvalidParameterError, match=r"^v must be 3 real numbers, got \(1\.0, 2\.0\)$"):
        C(v=(1.0, 2.0))
