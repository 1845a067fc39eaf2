"""The Jacobi master's one-step delay on the lift (study.jacobi_delay): the tip's z error after 2.5 s is the
delay's, not the estimator's, and only a controller that had both its state and its reference one step ahead
would remove it."""
import numpy as np
import pytest

from cosim.direct import simulate_direct
from study.jacobi_delay import delayed_loop, dz_after, lift, variant


@pytest.fixture(scope="module")
def runs():
    sc = lift(1e-3)
    return sc, {v: variant(sc, v) for v in ("zero delay", "jacobi", "predicted state", "reference preview", "both")}


def test_the_analysis_loop_without_compensation_is_the_jacobi_loop_to_the_bit(runs):
    sc, r = runs
    assert np.array_equal(delayed_loop(sc), r["jacobi"])
    d = simulate_direct(sc, delay=True)
    assert np.array_equal(r["jacobi"], np.abs(d["plant.p[3]"] - d["trajectory.p_ref[3]"]))


def test_with_the_payload_known_the_jacobi_error_after_the_lift_stays_and_scales_with_h(runs):
    sc, r = runs
    after = {v: dz_after(sc, dz) for v, dz in r.items()}
    assert after["zero delay"] < 1e-4                          # mm
    assert 0.012 < after["jacobi"] < 0.013
    half = lift(5e-4)
    ratio = dz_after(half, variant(half, "jacobi")) / after["jacobi"]
    assert 0.5 < ratio < 0.53, ratio                            # O(h)
    # neither the state predicted nor the reference one step ahead alone removes it
    assert after["predicted state"] > 1e-2 and after["reference preview"] > 1e-2
    # both together are the zero-delay loop, to the bit
    assert np.array_equal(r["both"], r["zero delay"]) and after["both"] < 1e-3
