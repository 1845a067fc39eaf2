r"""The plant's measurement model: seeded Gaussian noise on the joint angles and velocities and
quantisation, a pure function of ``(seed, step, channel)`` in integer arithmetic (splitmix64) and the
Box-Muller transform with ``math.log``, ``math.sqrt``, ``math.cos``, for a C generator to reproduce.
``step`` is the communication point's index, ``channel`` ``0 .. n-1`` the angles, ``n .. 2n-1`` the velocities of
``n`` joints.
Imports :mod:`math` only; ``docs/model.md`` (measurement noise) describes it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["splitmix64", "uniform", "gaussian", "quantise", "SensorModel"]

MASK = (1 << 64) - 1
GOLDEN = 0x9E3779B97F4A7C15
ROUND = 1.5 * 2.0 ** 52           # x + ROUND - ROUND rounds x to an integer (half to even), |x| < 2^51
TWO_PI = 2.0 * math.pi


def splitmix64(x: int) -> int:
    """One output of Steele, Lea and Flood's SplitMix64 for the state ``x`` (a 64-bit unsigned integer)."""
    z = (x + GOLDEN) & MASK
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
    return z ^ (z >> 31)


def uniform(seed: int, step: int, channel: int) -> float:
    """A number in (0, 1), a pure function of its arguments: 53 bits of a splitmix64 hash, plus half a bit."""
    key = splitmix64(splitmix64(splitmix64(seed & MASK) ^ (step & MASK)) ^ (channel & MASK))
    return ((key >> 11) + 0.5) * 2.0 ** -53


def gaussian(seed: int, step: int, channel: int) -> float:
    """A standard normal number (Box-Muller's cosine branch on two uniforms of channels ``2 c`` and ``2 c + 1``)."""
    u1 = uniform(seed, step, 2 * channel)
    u2 = uniform(seed, step, 2 * channel + 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(TWO_PI * u2)


def quantise(x: float, resolution: float) -> float:
    """``resolution * round(x / resolution)`` (``resolution = 0``: ``x``), straight-line arithmetic."""
    scale = resolution + (resolution == 0.0)              # 1 where there is no quantisation
    n = (x / scale + ROUND) - ROUND
    return (resolution != 0.0) * (n * scale) + (resolution == 0.0) * x


@dataclass(frozen=True)
class SensorModel:
    """Noise and quantisation of the measured joint angles and velocities (SI units, one value for all joints).

    Attributes
    ----------
    seed : int
        The random stream (0 .. 2^64 - 1).
    q_noise, qd_noise : float
        Standard deviations, rad and rad/s.
    q_resolution, qd_resolution : float
        Quantisation steps, rad and rad/s (0: none).
    """

    seed: int = 0
    q_noise: float = 0.0
    qd_noise: float = 0.0
    q_resolution: float = 0.0
    qd_resolution: float = 0.0

    @property
    def active(self) -> bool:
        """Whether a measurement differs from the state at all (else the state is passed on as it is)."""
        return any(v != 0.0 for v in (self.q_noise, self.qd_noise, self.q_resolution, self.qd_resolution))

    def measure(self, x: tuple, step: int) -> tuple:
        """The measured ``(q_1 .. q_n, qd_1 .. qd_n)`` of the state ``x`` (``2 n`` values) at communication point
        ``step``."""
        s = self.seed
        n = len(x) // 2
        out = []
        for c in range(2 * n):
            sigma, res = (self.q_noise, self.q_resolution) if c < n else (self.qd_noise, self.qd_resolution)
            out.append(quantise(x[c] + sigma * gaussian(s, step, c), res))
        return tuple(out)
