"""The end-pose robustness of payload estimation: the lift of experiment 2 (1 m up in z, 20 kg) ending at
several poses, each controller against nominal-model errors; peak and final errors side by side.

``python -m study.end_poses [--workers N]`` runs the grid (end pose x nominal model x controller, 64 direct
simulations) through the sweep engine (:mod:`arm_app.sweep`, the spec :func:`spec`: three grids of labels, each
label a set of ``--set`` overrides) and prints the markdown table of ``docs/comparison.md``. At exp2's own end
pose (link 2 vertical, link 3 horizontal) a tip mass and a link-gravity error push the same joints the same
way, so a wrong estimate cancels a wrong model; elsewhere it does not.

Imports: :mod:`arm_app.scenarios`, :mod:`arm_app.sweep`, :mod:`arm_app.sweep_spec`, :mod:`fmu_plant.arm`, numpy.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

from arm_app.scenarios import build_scenario
from arm_app.sweep_spec import Parameter, SweepSpec, check_spec

__all__ = ["END_POSES", "MODEL_ERRORS", "CONTROLLERS", "spec", "rows", "table", "markdown", "main"]

# the lift's start (x0, y0, z0), m; it ends 1 m higher
END_POSES = {"exp2": (0.8, 0.0, 0.6), "low reach": (0.9, 0.0, -0.3), "side": (1.0, 0.3, 0.0),
             "near": (0.5, 0.5, 0.3)}
MODEL_ERRORS = {"exact": {}, "links -30 %": {"m": 0.7}, "links +30 %": {"m": 1.3}, "lc3 +20 %": {"lc3": 1.2}}
CONTROLLERS = {
    "estimate (gradient)": {"controller.payload_estimation": True},
    "estimate (iv)": {"controller.payload_estimation": True, "controller.estimator": "iv"},
    "estimate (iv) + K_I rule": {"controller.payload_estimation": True, "controller.estimator": "iv",
                                 "controller.integral[1]": True, "controller.integral[2]": True,
                                 "controller.integral[3]": True},
    "joint PID": {"controller": "joint-pid"},
}
M_LOAD = 20.0   # kg


def _nominal(error: dict) -> dict:
    from fmu_plant.arm import ArmParams

    a = ArmParams()
    out = {}
    if "m" in error:
        f = error["m"]
        out.update({"controller.nominal.m2": a.m2 * f, "controller.nominal.m3": a.m3 * f})
        out.update({f"controller.nominal.I{k}[{i + 1}]": v * f for k, I in ((2, a.I2), (3, a.I3))
                    for i, v in enumerate(I)})
    if "lc3" in error:
        out["controller.nominal.lc3"] = a.lc3 * error["lc3"]
    return out


def _labels(name: str, sets: dict) -> Parameter:
    return Parameter(name, "grid", tuple(sets), sets=tuple((k, tuple(v.items())) for k, v in sets.items()))


def spec(poses=None, models=None, laws=None) -> SweepSpec:
    """The grid as a sweep: ``pose`` (the lift's start), ``model`` (the nominal links' error) and ``law`` (the
    controller), each a grid of labels (:data:`END_POSES`, :data:`MODEL_ERRORS`, :data:`CONTROLLERS`; all of
    them, or the labels given), on exp2 with 20 kg, every case through :func:`arm_app.direct.simulate_direct`."""
    poses = {k: {"trajectory.lift.x0": x, "trajectory.lift.y0": y, "trajectory.lift.z0": z}
             for k, (x, y, z) in END_POSES.items() if poses is None or k in poses}
    models = {k: _nominal(v) for k, v in MODEL_ERRORS.items() if models is None or k in models}
    laws = {k: v for k, v in CONTROLLERS.items() if laws is None or k in laws}
    return check_spec(SweepSpec(
        scenario="exp2", payload="mass", backend="direct", fixed=(("plant.m_load", M_LOAD),),
        parameters=(_labels("pose", poses), _labels("model", models), _labels("law", laws)),
        metrics=("max_deviation", "final_deviation"), cases_per_file=64))


def rows(results) -> dict:
    """``{(pose, model, law): {"peak_mm", "end_mm", "failed"}}`` of the sweep's results (``pyarrow.Table``):
    the peak ``max_n |p - p_ref|`` and the error at the end, mm (None where the case failed: its reason's
    exception name in ``failed``)."""
    d = results.to_pydict()
    out = {}
    for k in range(results.num_rows):
        key = (d["pose"][k], d["model"][k], d["law"][k])
        if d["failed"][k]:
            out[key] = {"peak_mm": None, "end_mm": None, "failed": d["reason"][k].split(":")[0]}
            continue
        end = np.sqrt(d["final_dev_x"][k] ** 2 + d["final_dev_y"][k] ** 2 + d["final_dev_z"][k] ** 2)
        out[key] = {"peak_mm": float(d["max_dev_norm"][k] * 1e3), "end_mm": float(end * 1e3), "failed": None}
    return out


def table(workers: int | None = None, client=None, progress: bool = False, sweep: SweepSpec | None = None) -> dict:
    """:func:`rows` of ``sweep`` (default: :func:`spec`, the whole grid) run by :func:`arm_app.sweep.run_sweep` (a
    ``LocalCluster`` of ``workers`` processes, or ``client``)."""
    from arm_app.sweep import read_results, run_sweep

    with tempfile.TemporaryDirectory(prefix="end-poses-") as d:
        report = run_sweep(spec() if sweep is None else sweep, Path(d) / "sweep", workers=workers, client=client,
                           progress=progress, echo=lambda s: None)
        if not report.complete:
            raise RuntimeError(f"the end-pose sweep did not complete: {report}")
        return rows(read_results(Path(d) / "sweep"))


def q_end(pose: str) -> tuple:
    """The joint angles at the end of the lift to ``pose`` (elbow up)."""
    x0, y0, z0 = END_POSES[pose]
    sc = build_scenario("exp2", "mass", {"trajectory.lift.x0": x0, "trajectory.lift.y0": y0, "trajectory.lift.z0": z0})
    return tuple(map(float, sc.model().inverse_kinematics(sc.trajectory.evaluate(sc.t_end)[0], elbow="up")))


def _cell(r: dict) -> str:
    if r["failed"] is not None:
        return "singular pose" if r["failed"] == "SingularPoseError" else r["failed"]
    return f"{r['peak_mm']:.1f} / {r['end_mm']:.3g}"


def markdown(results: dict) -> str:
    """The table of ``results`` (:func:`rows`): a line per end pose and nominal model it holds."""
    lines = ["| end pose (tip at 4 s), q2, q3 at it | nominal model | " + " | ".join(CONTROLLERS) + " |",
             "|---|---|" + "---|" * len(CONTROLLERS)]
    for p, (x0, y0, z0) in END_POSES.items():
        q = q_end(p) if any(k[0] == p for k in results) else None
        for err in MODEL_ERRORS:
            if (p, err, next(iter(CONTROLLERS))) not in results:
                continue
            head = f"{p} ({x0:g}, {y0:g}, {z0 + 1:g}) m, {np.degrees(q[1]):.0f}°, {np.degrees(q[2]):.0f}°"
            cells = [_cell(results[p, err, c]) for c in CONTROLLERS]
            lines.append(f"| {head} | {err} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m study.end_poses", description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: the machine's cores)")
    args = p.parse_args(argv)
    print(markdown(table(args.workers)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
