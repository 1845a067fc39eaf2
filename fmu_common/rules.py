"""Conditions on several parameters that no declared bound expresses (:class:`Rule`), each defined once: the
Python cores check them, and :func:`fmu_common.codegen.rule_c` traces the same condition into a C unit's check.

Imports :mod:`fmu_common.errors` and :mod:`fmu_common.xp`.
"""
from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass

from .errors import InvalidParameterError
from .xp import MATH, ArrayNamespace

__all__ = ["Rule"]

_FIELD = re.compile(r"\{(\d+|p)\}")


@dataclass(frozen=True)
class Rule:
    """A condition on the parameters ``names`` (FMI names, e.g. ``("lc2", "l2")``).

    Parameters
    ----------
    names : tuple of str
        The parameters the rule reads, in the order ``violated`` and ``message`` take them.
    violated : callable
        ``violated(xp, *values)``: true where the values break the rule. Straight-line arithmetic,
        comparisons and ``&``/``|`` over the array namespace ``xp`` (:class:`fmu_common.xp.ArrayNamespace`),
        so that :data:`fmu_common.xp.MATH` evaluates it and the tracer records it as C.
    message : str
        Why, as a :meth:`str.format` template: ``{0}``, ``{1}`` ... are the values (``repr`` in Python,
        ``%.17g`` in C), ``{p}`` is the prefix of the parameters' names (``nominal.`` in a controller).
    """

    names: tuple[str, ...]
    violated: Callable
    message: str

    def explain(self, *values, prefix: str = "") -> str:
        """The message for ``values``."""
        return self.message.format(*map(repr, values), p=prefix)

    def check(self, *values, prefix: str = "", xp: ArrayNamespace = MATH) -> None:
        """Raise :class:`~fmu_common.errors.InvalidParameterError` with the message where ``values`` break it."""
        if self.violated(xp, *values):
            raise InvalidParameterError(self.explain(*values, prefix=prefix))

    def printf(self, prefix: str = "") -> tuple[str, tuple[int, ...]]:
        """The message as a C format (each value ``%.17g``) and the positions of the values it prints."""
        order = []

        def field(m: re.Match) -> str:
            if m.group(1) == "p":
                return prefix.replace("%", "%%")
            order.append(int(m.group(1)))
            return "%.17g"

        parts = _FIELD.split(self.message)
        text = ""
        for i, part in enumerate(parts):
            if i % 2 == 0:
                text += part.replace("%", "%%")
            else:
                text += field(_FIELD.match("{" + part + "}"))
        return text, tuple(order)
