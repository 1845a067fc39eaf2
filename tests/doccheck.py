"""Comparing a generated block of documentation with what the code produces now.

Text must match exactly; numbers may differ by one unit of their last printed digit
(a value on a rounding boundary can print either way on another machine or
library version), so a freshness check fails on a changed result, not on the
last digit of a float.
"""
from __future__ import annotations

import re

__all__ = ["NUMBER", "assert_same_numbers"]

NUMBER = re.compile(r"[-+−]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


def _unit(token: str) -> float:
    """One unit of the last printed digit of ``token``."""
    mantissa, _, exp = token.lower().partition("e")
    decimals = len(mantissa.split(".", 1)[1]) if "." in mantissa else 0
    return 10.0 ** (-decimals + (int(exp) if exp else 0))


def _value(token: str) -> float:
    return float(token.replace("−", "-"))


def assert_same_numbers(actual: str, expected: str, what: str = "generated block") -> None:
    """Raise ``AssertionError`` naming the first difference between two renderings.

    Parameters
    ----------
    actual, expected : str
        The block in the document and the block the code renders now.
    what : str
        Named in the message (e.g. the document's path).
    """
    a_text, e_text = NUMBER.split(actual), NUMBER.split(expected)
    a_num, e_num = NUMBER.findall(actual), NUMBER.findall(expected)
    if a_text != e_text or len(a_num) != len(e_num):
        for i, (x, y) in enumerate(zip(actual.splitlines(), expected.splitlines())):
            if NUMBER.split(x) != NUMBER.split(y):
                raise AssertionError(f"{what} is stale (line {i + 1}):\n  doc:  {x}\n  code: {y}\nrun `make docs`")
        raise AssertionError(f"{what} is stale: its text differs from what the code renders; run `make docs`")
    for a, e in zip(a_num, e_num):
        tol = max(_unit(a), _unit(e)) * (1.0 + 1e-9)
        if abs(_value(a) - _value(e)) > tol:
            raise AssertionError(f"{what} is stale: {a} in the document, {e} computed now "
                                 f"(more than one unit of the last digit apart); run `make docs`")
