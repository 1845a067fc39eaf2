"""The bounds of a configuration's fields, declared once on the field and checked from there.

Holds :class:`Bounds`, :func:`bounded` (a dataclass field that carries its bounds) and
:func:`check_fields` (a core's ``__post_init__`` check). The parameter tables
(:mod:`fmu_common.params`) read the same bounds for the FMU's declaration, so the FMU, the core and the
command line's ``--set`` accept exactly the same values.

Imports: :mod:`fmu_common.errors`.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass

from .errors import InvalidParameterError

__all__ = ["Bounds", "bounded", "field_bounds", "check_fields", "REAL", "NON_NEGATIVE", "POSITIVE"]


@dataclass(frozen=True)
class Bounds:
    """The values a real field accepts: finite (or ``+inf`` where allowed) and within ``min``, ``max``.

    Attributes
    ----------
    min, max : float or None
        The bounds; None for none.
    min_exclusive, max_exclusive : bool
        The bound itself is refused (``> min``, ``< max``).
    allow_inf : bool
        ``+inf`` is accepted (e.g. "no velocity weight").
    optional : bool
        ``None`` is accepted (the core resolves it: a rule, a default).
    integer : bool
        An integer (an ``int``, or a float with an integral value; not a Boolean).
    unit : str
        Said after the bound's number in the message (``>= 0 rad/s``).
    why : str
        Said after the bound in the message, e.g. ``"(the shoulder is above the base)"``.
    """

    min: float | None = None
    max: float | None = None
    min_exclusive: bool = False
    max_exclusive: bool = False
    allow_inf: bool = False
    optional: bool = False
    integer: bool = False
    unit: str = ""
    why: str = ""

    def __post_init__(self) -> None:
        for side in ("min", "max"):
            if getattr(self, f"{side}_exclusive") and getattr(self, side) is None:
                raise ValueError(f"Bounds: {side}_exclusive without a {side}")

    def text(self) -> str:
        """The condition as the messages word it: ``> 0``, ``>= 0 rad/s``, ``in (0, 1)``, ``<= 0``."""
        lo, hi = self.min, self.max
        unit = f" {self.unit}" if self.unit else ""
        if lo is not None and hi is not None:
            return (f"in {'(' if self.min_exclusive else '['}{_num(lo)}, {_num(hi)}"
                    f"{')' if self.max_exclusive else ']'}{unit}")
        if lo is not None:
            return f"{'>' if self.min_exclusive else '>='} {_num(lo)}{unit}"
        if hi is not None:
            return f"{'<' if self.max_exclusive else '<='} {_num(hi)}{unit}"
        return "an integer" if self.integer else "a real number"

    def holds(self, v: float) -> bool:
        """Whether the float ``v`` is accepted."""
        if math.isnan(v) or (math.isinf(v) and not (self.allow_inf and v > 0)):
            return False
        if self.min is not None and (v < self.min or (self.min_exclusive and v == self.min)):
            return False
        return not (self.max is not None and (v > self.max or (self.max_exclusive and v == self.max)))

    def check(self, name: str, value) -> float | None:
        """``value`` as a float, or :class:`InvalidParameterError` naming ``name``, the condition and the value."""
        if value is None and self.optional:
            return None
        why = f" {self.why}" if self.why else ""
        if self.integer:
            integral = (not isinstance(value, bool) and isinstance(value, numbers.Real)
                        and math.isfinite(value) and value == int(value))
            if integral and self.holds(int(value)):
                return int(value)
            text = "" if self.min is None and self.max is None else " " + self.text()
            raise InvalidParameterError(f"{name} must be an integer{text}{why}, got {value!r}")
        if isinstance(value, bool) or value is None:
            raise InvalidParameterError(f"{name} must be a real number, got {value!r}")
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise InvalidParameterError(f"{name} must be a real number, got {value!r}") from None
        if self.holds(v):
            return v
        if math.isnan(v) or (math.isinf(v) and not (self.allow_inf and v > 0)):
            if self.min is None and self.max is None:
                raise InvalidParameterError(f"{name} must be finite{why}, got {v!r}")
            extra = " (inf allowed)" if self.allow_inf else " and finite"
            raise InvalidParameterError(f"{name} must be {self.text()}{extra}{why}, got {v!r}")
        raise InvalidParameterError(f"{name} must be {self.text()}{why}, got {v!r}")


def _num(x: float) -> str:
    """A bound as the messages write it: ``0``, ``1000``, ``2147483647``, ``0.001``."""
    return str(int(x)) if float(x).is_integer() and abs(x) < 2 ** 53 else f"{x:g}"


REAL = Bounds()                                   # any finite real
NON_NEGATIVE = Bounds(min=0.0)
POSITIVE = Bounds(min=0.0, min_exclusive=True)


def bounded(default=dataclasses.MISSING, *, bounds: Bounds = REAL, size: int = 1, default_factory=dataclasses.MISSING,
            **kw):
    """A dataclass field of ``size`` reals (1: a scalar, else a tuple) that accepts what ``bounds`` accepts.

    ``kw`` are :class:`Bounds`'s attributes, for a field's own bounds (``bounded(1.0, min=0.0)``).
    """
    if kw:
        bounds = dataclasses.replace(bounds, **kw)
    return dataclasses.field(default=default, default_factory=default_factory,
                             metadata={"bounds": bounds, "size": size})


def field_bounds(config_type: type, name: str) -> tuple[Bounds, int] | None:
    """The ``(bounds, size)`` of a field declared with :func:`bounded` (None for another field)."""
    f = {f.name: f for f in dataclasses.fields(config_type)}[name]
    if "bounds" not in f.metadata:
        return None
    return f.metadata["bounds"], f.metadata["size"]


def check_fields(obj, names=None) -> None:
    """Check and convert (to floats, tuples of floats) the :func:`bounded` fields of a frozen dataclass.

    ``names``: only these fields (default: every bounded field, in declaration order). A tuple's entries
    are named ``name[i]`` (from 1); one number stands for all of a tuple's entries.
    Raises :class:`InvalidParameterError` for the first value refused.
    """
    for f in dataclasses.fields(obj):
        if "bounds" not in f.metadata or (names is not None and f.name not in names):
            continue
        b, size = f.metadata["bounds"], f.metadata["size"]
        value = getattr(obj, f.name)
        if size == 1:
            out = b.check(f.name, value)
        else:
            if value is None and b.optional:
                continue
            if isinstance(value, numbers.Real) and not isinstance(value, bool):
                items = (value,) * size               # one number for every entry
            else:
                try:
                    items = tuple(value)
                except TypeError:
                    raise InvalidParameterError(f"{f.name} must be {size} real numbers, got {value!r}") from None
            if len(items) != size:
                raise InvalidParameterError(f"{f.name} must be {size} real numbers, got {value!r}")
            out = tuple(b.check(f"{f.name}[{i}]", x) for i, x in enumerate(items, start=1))
        object.__setattr__(obj, f.name, out)
