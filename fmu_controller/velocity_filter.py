r"""The law's complementary filter of the measured joint velocities: below the crossover
:math:`\omega_c` the measured angles' difference quotient, above it the measured velocity,
:math:`\hat{\dot q} = \tilde{\dot q} + F_{\omega_c}((\tilde q_k - \tilde q_{k-1})/h - \tilde{\dot q})`.
Imports :mod:`math` and the namespace :data:`fmu_common.xp.MATH`; the reasoning is in ``docs/model.md``
(measurement noise).
"""
from __future__ import annotations

import math

from fmu_common.xp import MATH

__all__ = ["VelocityFilter"]


class VelocityFilter:
    """The filter's state ``(x[n], q[n], h)``: the low-passed difference, the last measured angles and the
    open sample's length (0 before the first sample), for ``n`` joints (``size = 2 n + 1``; ``n`` the law's
    nominal model's)."""

    def __init__(self, bandwidth: float, n: int) -> None:
        self.bandwidth = float(bandwidth)
        self.n = n
        self.size = 2 * n + 1
        self.reset()

    def reset(self) -> None:
        self.state = (0.0,) * self.size

    def _next(self, q, measured) -> tuple:
        n, state = self.n, self.state
        x, p, h = state[:n], state[n:2 * n], state[2 * n]
        where = MATH.where
        on = where(h > 0.0, 1.0, 0.0)                    # 0 before the first sample: no difference quotient yet
        alpha = -math.expm1(-self.bandwidth * h)         # 0 for h = 0
        inv_h = on / where(h > 0.0, h, 1.0)
        return tuple(xi + alpha * ((float(qi) - pi) * inv_h - float(m) - xi) * on
                     for xi, pi, qi, m in zip(x, p, q, measured))

    def estimate(self, q, measured) -> tuple:
        """The filtered velocity for the measurements ``q``, ``measured`` at the current sample (pure)."""
        return tuple(float(m) + x for m, x in zip(measured, self._next(q, measured)))

    def advance(self, q, measured, h: float) -> None:
        """Close the sample at the measurements ``q``, ``measured`` and open the next one of ``h`` seconds."""
        self.state = (*self._next(q, measured), *(float(v) for v in q), float(h))
