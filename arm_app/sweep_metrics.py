"""Figures of merit of one sweep case from its time series (the times, the tip deviation, the commanded torque;
leading batch axes allowed): one definition for every backend. The columns are named per task axis and joint of
the arm's plant (its ``task`` labels and ``n`` joints): the paper arm's (:data:`COLUMNS_OF`) or a described arm's
(:func:`metric_columns`).

May import: :mod:`fmu_common.params`, :mod:`fmu_plant.plant_unit` (the arms' sizes), :mod:`arm_app.wiring`.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, fields

import numpy as np

from fmu_common.params import indices
from fmu_plant.plant_unit import ARM_PLANT

__all__ = ["AXES", "COLUMNS_OF", "METRICS", "SeriesMetrics", "arm_sizes", "metric_columns", "result_metrics",
           "series_metrics", "settling_time"]


@functools.cache
def arm_sizes(arm: str | None = None) -> tuple[tuple, int]:
    """``(task axes, joints)`` of the paper arm's plant (``arm`` None: :data:`fmu_plant.plant_unit.ARM_PLANT`) or
    of the plant of the arm described by ``fmu_plant/arms/<arm>.toml`` (planar2: ``(("x", "z"), 2)``)."""
    from fmu_plant.plant_unit import described_unit

    unit = ARM_PLANT if arm is None else described_unit(arm)
    return tuple(unit.task), int(unit.n)


def metric_columns(arm: str | None = None) -> dict[str, tuple]:
    """Metric group -> the columns it records, one per task axis or joint of ``arm`` (:func:`arm_sizes`): for
    planar2 ``max_dev_x``, ``max_dev_z``, ``max_dev_norm``, ..., ``peak_tau_1``, ``peak_tau_2``."""
    axes, n = arm_sizes(arm)
    return {"max_deviation": (*(f"max_dev_{a}" for a in axes), "max_dev_norm"),
            "final_deviation": tuple(f"final_dev_{a}" for a in axes),
            "settling_time": ("settling_time", "late_dev_norm"),
            "peak_torque": tuple(f"peak_tau_{j}" for j in indices(n)),
            "saturation_time": ("saturation_time",)}


AXES = arm_sizes()[0]                     # the paper arm's tip coordinates, one column per axis: max_dev_x, ...
COLUMNS_OF = metric_columns()             # metric group -> the paper arm's columns (per axis or per joint)
METRICS = tuple(COLUMNS_OF)


@dataclass(frozen=True)
class SeriesMetrics:
    """The metrics of one case (scalars) or of a batch (arrays with the batch's leading shape).

    Attributes
    ----------
    max_dev : (..., m) array
        ``max_n |e_n,i|`` per axis, m.
    max_dev_norm : (...) array
        ``max_n ||e_n||``, m.
    final_dev : (..., m) array
        ``e_N`` per axis (signed), m.
    settling_time : (...) array
        :func:`settling_time` of ``||e||`` in the band, counted from ``settle_from``, s (NaN: never settles).
    late_dev_norm : (...) array
        ``max ||e_n||`` over ``t_n >= settle_from``, m.
    peak_tau : (..., J) array
        ``max_n |tau_n,j|`` per joint, N m (commanded torque).
    saturation_time : (...) array
        ``sum_n (t_{n+1} - t_n) [any_j |tau_n,j| > tau_max_j]``, s: how long the plant clipped the command.
    """

    max_dev: np.ndarray
    max_dev_norm: np.ndarray
    final_dev: np.ndarray
    settling_time: np.ndarray
    late_dev_norm: np.ndarray
    peak_tau: np.ndarray
    saturation_time: np.ndarray

    def case(self, k: int) -> SeriesMetrics:
        """The metrics of case ``k`` of a batch (the leading axis)."""
        return SeriesMetrics(*(getattr(self, f.name)[k] for f in fields(self)))

    def columns(self, axes: tuple = AXES) -> dict[str, np.ndarray]:
        """Column name (see :func:`metric_columns`) -> values; ``axes`` names the task axes (default: the paper
        arm's x, y, z), the joints are counted ``1 ..`` from ``peak_tau``.

        Raises
        ------
        ValueError
            ``axes`` has not one name per task axis of ``max_dev``.
        """
        if len(axes) != np.shape(self.max_dev)[-1]:
            raise ValueError(f"the metrics have {np.shape(self.max_dev)[-1]} task axes, named {axes!r}")
        joints = indices(np.shape(self.peak_tau)[-1])
        return {**{f"max_dev_{a}": self.max_dev[..., k] for k, a in enumerate(axes)},
                "max_dev_norm": self.max_dev_norm,
                **{f"final_dev_{a}": self.final_dev[..., k] for k, a in enumerate(axes)},
                "settling_time": self.settling_time, "late_dev_norm": self.late_dev_norm,
                **{f"peak_tau_{j}": self.peak_tau[..., k] for k, j in enumerate(joints)},
                "saturation_time": self.saturation_time}


def settling_time(t, err, band: float):
    r"""The time from which ``err`` stays within ``band`` to the end of the series.

    .. math:: T_s = t_k, \quad k = \min\{k : |err_m| \le band \;\forall m \ge k\}

    Parameters
    ----------
    t : (n,) array
        Sample times (shift them to count from an event, e.g. ``t - t_stop``).
    err : (..., n) array
        The error, compared by magnitude.
    band : float

    Returns
    -------
    float or array
        ``t[k]``; ``t[0]`` if the error never leaves the band; NaN if the last sample is outside it.
    """
    t = np.asarray(t, dtype=float)
    outside = np.abs(np.asarray(err, dtype=float)) > band
    n = outside.shape[-1]
    last_outside = n - 1 - outside[..., ::-1].argmax(axis=-1)
    k = np.where(outside.any(axis=-1), last_outside + 1, 0)
    out = np.where(k < n, t[np.minimum(k, n - 1)], np.nan)
    return float(out) if out.ndim == 0 else out


def series_metrics(t, dev, tau, tau_max, settle_band: float, settle_from: float) -> SeriesMetrics:
    """All metrics of :class:`SeriesMetrics` from the series of one case or of a batch.

    Parameters
    ----------
    t : (n,) array
        Sample times ``t0 + n h``, s.
    dev : (..., n, m) array
        Tip deviation ``p - p_ref`` (m task axes), m.
    tau : (..., n, J) array
        Commanded torque (J joints), N m.
    tau_max : (..., J) array
        The plant's torque limits, N m.
    settle_band : float
        Band of ``||e||`` for the settling time, m.
    settle_from : float
        Start of the settling window (e.g. the end of the motion), s; at most ``t[-1]``.
    """
    t = np.asarray(t, dtype=float)
    dev, tau = np.asarray(dev, dtype=float), np.asarray(tau, dtype=float)
    norm = np.linalg.norm(dev, axis=-1)
    late = t >= settle_from - 1e-12
    held = (np.abs(tau[..., :-1, :]) > np.asarray(tau_max, dtype=float)[..., None, :]).any(axis=-1)
    return SeriesMetrics(max_dev=np.abs(dev).max(axis=-2), max_dev_norm=norm.max(axis=-1),
                         final_dev=dev[..., -1, :],
                         settling_time=np.asarray(settling_time(t[late] - settle_from, norm[..., late], settle_band)),
                         late_dev_norm=norm[..., late].max(axis=-1),
                         peak_tau=np.abs(tau).max(axis=-2),
                         saturation_time=(held * np.diff(t)).sum(axis=-1))


def result_metrics(result: np.ndarray, tau_max, settle_band: float, settle_from: float) -> SeriesMetrics:
    """:func:`series_metrics` of a structured result (direct simulation or co-simulation, same columns)."""
    from .wiring import deviation, vector_columns

    tau = np.column_stack([result[c] for c in vector_columns(result, "controller.tau")])
    return series_metrics(result["time"], deviation(result), tau, tau_max, settle_band, settle_from)
