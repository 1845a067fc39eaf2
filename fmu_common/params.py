"""Declarative parameter tables: one table per unit maps a core's configuration dataclass to FMI variables.

Holds :class:`Var` (one FMI variable), :func:`vec` (``x[1..n]``), :class:`Param` (one field as one variable or
a vector; its bounds are the field's, :mod:`fmu_common.bounds`), :class:`Nested` (a configuration inside
another, under a prefix) and :class:`ParameterTable` (the variables, the FMI values of a configuration and the
configuration of FMI values). How the tables give the FMU's variables, start values and the docs' tables:
``docs/interface.md``.

Imports: :mod:`fmu_common.bounds`.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping
import math
from dataclasses import dataclass

from .bounds import field_bounds

__all__ = ["Var", "vec", "indices", "Param", "Nested", "ParameterTable"]


def indices(n: int) -> range:
    """The FMI indices ``1 .. n`` of a vector of ``n`` entries."""
    return range(1, n + 1)


@dataclass(frozen=True)
class Var:
    """One FMI variable as the slaves declare it: name, causality, unit, description, type, range.

    Attributes
    ----------
    name : str
        FMI name, e.g. ``m2`` or ``dx_max[3]``.
    causality : {"parameter", "input", "output"}
    unit : str or None
        Unit name (``"1"`` for dimensionless, None for Booleans and strings).
    description : str
    kind : type
        ``float`` (Real), ``bool`` (Boolean), ``int`` (Integer) or ``str`` (String).
    allow_inf : bool
        A Real that may be ``+inf`` (written ``INF`` in the model description).
    min, max : float or None
        Bounds of the values the core accepts.
    min_exclusive, max_exclusive : bool
        The bound itself is not accepted (``> min``, ``< max``). FMI 2.0 declares inclusive
        bounds only, so an exclusive bound is left out of the model description (a declared
        ``min`` is a legal value) and checked by the FMU, which refuses the bound itself.
    tunable : bool
        A parameter that may also be set in step mode (``variability="tunable"``; a timed event).
    """

    name: str
    causality: str
    unit: str | None
    description: str
    kind: type = float
    allow_inf: bool = False
    min: float | None = None
    max: float | None = None
    min_exclusive: bool = False
    max_exclusive: bool = False
    tunable: bool = False

    @property
    def declared_min(self) -> float | None:
        """The ``min`` attribute of the model description (None for none or an exclusive bound)."""
        return None if self.min_exclusive else self.min

    @property
    def declared_max(self) -> float | None:
        """The ``max`` attribute of the model description (None for none or an exclusive bound)."""
        return None if self.max_exclusive else self.max

    def bounds_text(self) -> str:
        """The accepted range: ``[0, inf]``, ``(0, 1)`` (a parenthesis: the bound is excluded), ``-`` for none."""
        if self.min is None and self.max is None:
            return "-"
        lo = "-inf" if self.min is None else f"{self.min:g}"
        hi = "inf" if self.max is None else f"{self.max:g}"
        return f"{'(' if self.min_exclusive else '['}{lo}, {hi}{')' if self.max_exclusive else ']'}"


def vec(name: str, causality: str, unit, description: str, kind=float, allow_inf=False,
        min=None, max=None, min_exclusive=False, max_exclusive=False, *, size: int, labels=None) -> list[Var]:
    """``size`` indexed variables ``name[1..size]`` (joints 1 .. n, or task coordinates): the caller gives the
    size, its unit's model's (``n`` joints, ``m`` task axes).

    ``labels``: one word per entry put in the descriptions instead of the index (``("x", "z")``)."""
    if isinstance(size, bool) or not isinstance(size, int) or size < 1:
        raise ValueError(f"vec {name!r}: size must be an integer >= 1, got {size!r}")
    if labels is not None and len(labels) != size:
        raise ValueError(f"vec {name!r}: {size} entries need {size} labels, got {labels!r}")
    return [Var(f"{name}[{i}]", causality, unit, f"{description} ({i if labels is None else labels[i - 1]})", kind,
                allow_inf, min, max, min_exclusive, max_exclusive=max_exclusive) for i in indices(size)]


@dataclass(frozen=True)
class Param:
    """One field of a configuration dataclass as one FMI variable or a vector ``name[1..n]``.

    Attributes
    ----------
    field : str
        Attribute of the configuration dataclass.
    unit : str or None
    description : str
        Of the whole field; a vector's variables get `` (1)`` .. `` (n)``.
    kind : type
        ``float``, ``bool``, ``int`` or ``str``.
    size : int
        1 (a scalar) or the vector's ``n >= 1`` entries (a field declared with
        :func:`fmu_common.bounds.bounded` gives its own size).
    name : str or None
        FMI name if it differs from ``field``.
    sentinel : object
        The FMI value that stands for the configuration's ``None`` (a vector: per
        entry); ``None`` if the field is never ``None``.
    min, max : float or None
        Bounds of every variable of the field (see :class:`Var`).
    allow_inf : bool
        A Real that may be ``+inf``.
    min_exclusive, max_exclusive : bool
        The core needs ``> min`` (``< max``): the bound is not declared in the model description.
    tunable : bool
        May be set in step mode too (``variability="tunable"``): the slave rebuilds its core from the
        new values and keeps its state.
    infinity : float or None
        The FMI value that stands for the configuration's ``+inf`` (e.g. ``0.0``: "no limit"), so that
        the FMU declares no infinite start value (which several masters refuse).
    choices : tuple of str
        A selection: the configuration holds one of these strings, the FMU an Integer ``1 .. n``
        (``choices[i - 1]``), declared with ``min=1``, ``max=n`` and the labels in its description. SSP
        masters that import no String parameter (OMSimulator) then set it like any other.
    """

    field: str
    unit: str | None
    description: str
    kind: type = float
    size: int = 1
    name: str | None = None
    sentinel: object = None
    min: float | None = None
    max: float | None = None
    allow_inf: bool = False
    min_exclusive: bool = False
    max_exclusive: bool = False
    tunable: bool = False
    choices: tuple = ()
    infinity: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.size, bool) or not isinstance(self.size, int) or self.size < 1:
            raise ValueError(f"Param {self.field!r}: size must be an integer >= 1, got {self.size!r}")
        for side, bound in (("min", self.min), ("max", self.max)):
            if getattr(self, f"{side}_exclusive") and bound is None:
                raise ValueError(f"Param {self.field!r}: {side}_exclusive without a {side}")
        if self.choices and (self.kind is not str or self.size != 1):
            raise ValueError(f"Param {self.field!r}: choices need kind str and size 1")

    def with_field_bounds(self, config_type: type) -> Param:
        """This entry with the bounds and size its field declares (:func:`fmu_common.bounds.bounded`).

        The FMI bound is the field's, except where the FMI value at the bound stands for ``None`` (the
        sentinel) or ``+inf`` (``infinity``): there the FMI bound is inclusive, since the FMU accepts that value.
        A bound the field does not declare may be the entry's own: one that only the FMU declares, as the
        consequence of a rule (a centre of mass on its link is >= 0).
        """
        declared = field_bounds(config_type, self.field)
        if declared is None:
            return self
        b, size = declared
        for side in ("min", "max"):
            if getattr(b, side) is not None and (getattr(self, side) is not None or getattr(self, f"{side}_exclusive")):
                raise ValueError(f"Param {self.field!r}: {side} declared twice (the field {config_type.__name__}."
                                 f"{self.field} declares it)")
        if self.allow_inf:
            raise ValueError(f"Param {self.field!r}: allow_inf is the field's (bounded(..., allow_inf=True))")
        if self.size not in (1, size):
            raise ValueError(f"Param {self.field!r}: size {self.size} but the field has {size}")
        stand_ins = {v for v in (self.sentinel, self.infinity) if v is not None}
        lo = (b.min, b.min_exclusive and b.min not in stand_ins) if b.min is not None else (self.min,
                                                                                             self.min_exclusive)
        hi = (b.max, b.max_exclusive and b.max not in stand_ins) if b.max is not None else (self.max,
                                                                                             self.max_exclusive)
        return dataclasses.replace(self, size=size, min=lo[0], min_exclusive=lo[1], max=hi[0], max_exclusive=hi[1],
                                   allow_inf=b.allow_inf and self.infinity is None)

    def code(self, label) -> int:
        """The FMI Integer of the selection ``label`` (ValueError naming the labels)."""
        if label not in self.choices:
            raise ValueError(f"{self.base} must be one of {self.choices}, got {label!r}")
        return self.choices.index(label) + 1

    def label(self, code) -> str:
        """The selection of the FMI Integer ``code`` (ValueError naming the codes)."""
        if isinstance(code, bool) or not isinstance(code, int) or not 1 <= code <= len(self.choices):
            raise ValueError(f"{self.base} must be one of {self._legend()}, got {code!r}")
        return self.choices[code - 1]

    def _legend(self) -> str:
        return ", ".join(f"{i} ({c})" for i, c in enumerate(self.choices, start=1))

    @property
    def base(self) -> str:
        return self.name or self.field

    def fmi_names(self, prefix: str = "") -> tuple[str, ...]:
        """``(prefix+name,)`` or ``(prefix+name[1], .., prefix+name[n])``."""
        if self.size == 1:
            return (prefix + self.base,)
        return tuple(f"{prefix}{self.base}[{i}]" for i in indices(self.size))

    def to_fmi(self, value) -> tuple:
        """FMI values of the field's configuration value (``None`` becomes the sentinel, a selection its code)."""
        if self.choices:
            return (self.code(value),)
        items = (value,) if self.size == 1 else tuple(value)
        if self.infinity is not None:
            items = tuple(self.infinity if v == math.inf else v for v in items)
        return tuple(self.sentinel if v is None else v for v in items)

    def variables(self, prefix: str = "", describe: str = "") -> list[Var]:
        """The field's FMI parameters (a vector's descriptions end in `` (1)`` .. `` (n)``)."""
        names = self.fmi_names(prefix)
        if self.choices:
            return [Var(names[0], "parameter", None, f"{describe}{self.description}: {self._legend()}", int,
                        min=1, max=len(self.choices), tunable=self.tunable)]
        return [Var(name, "parameter", self.unit, describe + self.description + (f" ({i})" if self.size > 1 else ""),
                    self.kind, self.allow_inf, self.min, self.max, self.min_exclusive,
                    max_exclusive=self.max_exclusive, tunable=self.tunable)
                for i, name in enumerate(names, start=1)]

    def from_fmi(self, values: tuple):
        """The configuration value of FMI values (the sentinel becomes ``None``, a code its selection)."""
        if self.choices:
            return self.label(values[0])
        if self.infinity is not None:
            values = tuple(math.inf if v == self.infinity else v for v in values)
        if self.sentinel is not None:
            values = tuple(None if v == self.sentinel else v for v in values)
        return values[0] if self.size == 1 else tuple(values)


@dataclass(frozen=True)
class Nested:
    """A configuration inside a configuration (e.g. ``ControllerConfig.nominal``, an ``ArmParams``).

    Attributes
    ----------
    field : str
        Attribute of the outer configuration holding the inner one.
    table : ParameterTable
        The inner configuration's table.
    prefix : str
        Prefix of the inner variables' FMI names, e.g. ``"nominal."``.
    shared : tuple of str
        Inner fields taken from the outer field of the same name (not FMI variables
        of their own).
    describe : str
        Prefix of the inner variables' descriptions.
    """

    field: str
    table: ParameterTable
    prefix: str
    shared: tuple = ()
    describe: str = ""


class ParameterTable:
    """The FMI parameters of one configuration dataclass (see the module docstring).

    Parameters
    ----------
    config_type : type
        A dataclass whose defaults are the unit's defaults and whose
        ``__post_init__`` validates a configuration.
    entries : sequence of Param or Nested
        Every field exposed, in the order of the FMU's variables.
    """

    def __init__(self, config_type: type, entries) -> None:
        self.config_type = config_type
        known = {f.name for f in dataclasses.fields(config_type)}
        for e in entries:
            if e.field not in known:
                raise ValueError(f"{config_type.__name__} has no field {e.field!r}")
        self.entries = tuple(e if isinstance(e, Nested) else e.with_field_bounds(config_type) for e in entries)

    def _params(self, exclude=()):
        return [e for e in self.entries if e.field not in exclude]

    # ------------------------------------------------------------------ declarations
    def variables(self, prefix: str = "", describe: str = "", exclude=()) -> list[Var]:
        """The FMI parameters, in table order (``exclude``: fields left out)."""
        out = []
        for e in self._params(exclude):
            if isinstance(e, Nested):
                out += e.table.variables(prefix + e.prefix, describe + e.describe, e.shared)
                continue
            out += e.variables(prefix, describe)
        return out

    # ------------------------------------------------------------------ values
    def values(self, config=None, prefix: str = "", exclude=()) -> dict:
        """``{FMI name: value}`` of ``config`` (default: the dataclass's defaults: the start values)."""
        config = self.config_type() if config is None else config
        out = {}
        for e in self._params(exclude):
            value = getattr(config, e.field)
            if isinstance(e, Nested):
                out.update(e.table.values(value, prefix + e.prefix, e.shared))
            else:
                out.update(zip(e.fmi_names(prefix), e.to_fmi(value)))
        return out

    def config(self, values: Mapping, prefix: str = "", **given):
        """The configuration of FMI ``values`` (validated by the dataclass); ``given`` sets fields directly."""
        kwargs = dict(given)
        for e in self.entries:
            if e.field in kwargs:
                continue
            if isinstance(e, Nested):
                shared = {name: kwargs.get(name, self._shared_value(values, prefix, name)) for name in e.shared}
                kwargs[e.field] = e.table.config(values, prefix + e.prefix, **shared)
            else:
                kwargs[e.field] = e.from_fmi(tuple(values[n] for n in e.fmi_names(prefix)))
        return self.config_type(**kwargs)

    def _shared_value(self, values, prefix, name):
        entry = next(e for e in self.entries if e.field == name and isinstance(e, Param))
        return entry.from_fmi(tuple(values[n] for n in entry.fmi_names(prefix)))
