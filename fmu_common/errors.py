"""The exceptions every core raises (no dependency: the trajectory unit needs them without the arm).

Imports: the standard library only.
"""

__all__ = ["InvalidParameterError", "SingularPoseError", "UnreachablePoseError", "InvalidInputError"]


class InvalidParameterError(ValueError):
    """A physical or numerical parameter is out of its valid range."""


class SingularPoseError(ValueError):
    """The task-space Jacobian is singular (or too close to it) at this pose."""


class UnreachablePoseError(ValueError):
    """A task-space position lies outside the arm's workspace."""


class InvalidInputError(ValueError):
    """An input signal is NaN or infinite."""
