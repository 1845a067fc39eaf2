"""The guard of every FMI entry point of a pythonfmu slave: :func:`fmi_call` catches whatever the method raises, logs
it and returns a value of the type pythonfmu's C++ expects; :class:`Refused` is a refusal with its reason.
Behaviour per call: ``docs/interface.md``.

Imports: pythonfmu.enums.
"""
from __future__ import annotations

import functools
import inspect

from pythonfmu.enums import Fmi2Status

__all__ = ["Refused", "fmi_call", "refusal"]


class Refused(Exception):
    """An FMI call refused for ``reason`` (logged by :func:`fmi_call`, never raised to the host);
    ``consequence`` says what follows, if more than "no effect"."""

    def __init__(self, reason: str, consequence: str = "") -> None:
        super().__init__(reason)
        self.consequence = consequence


def fmi_call(name: str, fallback=None, status: Fmi2Status = Fmi2Status.error):
    """Guard one method that pythonfmu's C++ calls (the one mechanism for every entry point).

    Whatever the method raises is caught: :class:`Refused` is logged as
    ``"<reason>: <name> refused"``, any other exception as an internal error
    naming its type and message. The guarded call then returns
    ``fallback(*args)`` if ``fallback`` is callable, else ``fallback``: a value of
    the type the C++ expects, so that the host sees ``fmi2OK`` (or ``fmi2Discard``
    when a ``doStep`` returns False), never ``fmi2Fatal``.
    """
    def wrap(method):
        def refuse(self, exc: BaseException, args: tuple):
            self.error(refusal(name, exc), status)
            return fallback(*args) if callable(fallback) else fallback

        # the hot calls take one or two arguments: a wrapper of that signature calls the method
        # directly (``*args`` would cost a call frame of its own, about 75 ns per call)
        arity = _positional_arity(method)
        if arity == 1:
            def guarded(self, a):
                try:
                    return method(self, a)
                except BaseException as exc:  # noqa: BLE001 - an exception would be fmi2Fatal, then a crash
                    return refuse(self, exc, (a,))
        elif arity == 2:
            def guarded(self, a, b):
                try:
                    return method(self, a, b)
                except BaseException as exc:  # noqa: BLE001
                    return refuse(self, exc, (a, b))
        else:
            def guarded(self, *args):
                try:
                    return method(self, *args)
                except BaseException as exc:  # noqa: BLE001
                    return refuse(self, exc, args)
        return functools.wraps(method)(guarded)
    return wrap


def _positional_arity(method) -> int | None:
    """The number of arguments after ``self`` if ``method`` takes exactly that many positional ones
    (no defaults, no ``*args``, no keywords), else None."""
    params = list(inspect.signature(method).parameters.values())[1:]
    if all(p.kind is p.POSITIONAL_OR_KEYWORD and p.default is p.empty for p in params):
        return len(params)
    return None


def refusal(call: str, exc: BaseException) -> str:
    """The message of a refused call (never raises, whatever the exception's ``__str__`` does)."""
    try:
        if isinstance(exc, Refused):
            return f"{exc}: {call} refused" + (f", {exc.consequence}" if exc.consequence else "")
        return f"internal error {type(exc).__name__}: {exc}: {call} refused"
    except BaseException:  # noqa: BLE001
        return f"internal error {type(exc).__name__}: {call} refused"
