r"""The torque limit in the task-space law: the commanded task acceleration scaled so that
:math:`|\tau_b + s (\tau - \tau_b)| \le \tau_{max}` (:math:`\tau_b` the torque at zero task acceleration).
Imports nothing; the reasoning is in ``docs/model.md`` (beyond the torque limit).
"""
from __future__ import annotations

__all__ = ["limit_scale"]


def limit_scale(xp, tau, tau_b, tau_max) -> tuple:
    """``(tau_scaled, s, limited)``: the torque with the task acceleration scaled by ``s`` (see the module
    docstring), and whether the bias ``tau_b`` alone exceeds a limit, for any number of joints. Straight-line
    arithmetic on ``xp``."""
    s = 1.0
    limited = False
    for t, b, m in zip(tau, tau_b, tau_max):
        d = t - b
        room = xp.where(d > 0.0, m - b, -m - b)            # from the bias to the limit the step goes towards
        nonzero = abs(d) > 0.0
        si = xp.where(nonzero, room / xp.where(nonzero, d, 1.0), 1.0)
        s = xp.where(si < s, si, s)
        limited = limited | (abs(b) > m)
    s = xp.clip(s, 0.0, 1.0)
    return tuple(b + s * (t - b) for t, b in zip(tau, tau_b, strict=True)), s, limited
