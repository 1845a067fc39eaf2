"""The plant's measurement model: the generator's bits, its statistics, quantisation, and the same bits in
the direct simulation and through the FMUs; the estimator and the law under that noise."""
import math

import numpy as np
import pytest

from arm_app.direct import simulate_direct
from arm_app.scenarios import build_scenario
from fmu_common.errors import InvalidParameterError
from fmu_plant.parameters import PlantConfig
from fmu_plant.sensor import SensorModel, gaussian, quantise, splitmix64, uniform
from study.experiments import replay_payload_estimate


def test_generator_bits_are_pinned():
    """SplitMix64's published first output for the state 0, and values a C generator must reproduce."""
    assert splitmix64(0) == 0xE220A8397B1DCDAF
    assert splitmix64(1234567) == 0x599ED017FB08FC85
    assert gaussian(1, 0, 0) == float.fromhex("-0x1.840a5972a2030p-1")
    assert gaussian(1, 1, 5) == float.fromhex("-0x1.fcf1084baf67ap-3")
    assert uniform(2 ** 31 - 1, 10 ** 9, 11) == float.fromhex("0x1.8ea62b25a731cp-1")


def test_generator_statistics():
    g = np.array([[gaussian(3, n, c) for c in range(6)] for n in range(20000)])
    assert abs(g.mean()) < 4 / math.sqrt(g.size) and abs(g.std() - 1.0) < 0.01
    c = np.corrcoef(np.hstack([g, np.roll(g, 1, axis=0)]).T)
    off = c - np.diag(np.diag(c))
    assert np.abs(off).max() < 0.03                     # channels and consecutive steps uncorrelated
    assert gaussian(3, 0, 0) != gaussian(4, 0, 0)       # the seed selects the stream
    u = np.array([uniform(0, n, 0) for n in range(10000)])
    assert 0.0 < u.min() and u.max() < 1.0 and abs(u.mean() - 0.5) < 0.01


def test_quantise_rounds_to_the_resolution():
    assert quantise(0.12345, 1e-3) == 0.123 and quantise(0.0015, 1e-3) == 0.002 and quantise(-0.0005, 1e-3) == 0.0
    assert quantise(1.2345678, 0.0) == 1.2345678
    x = np.random.default_rng(1).uniform(-10, 10, 1000)
    r = 2 * math.pi / 2 ** 16                           # a 16-bit encoder
    err = np.array([quantise(v, r) - v for v in x])
    assert np.abs(err).max() <= r / 2 * (1 + 1e-9)


def test_sensor_parameters_are_checked():
    with pytest.raises(InvalidParameterError, match=r"q_noise must be >= 0, got -1\.0"):
        PlantConfig(q_noise=-1.0)
    with pytest.raises(InvalidParameterError, match=r"noise_seed must be an integer in \[0, 2147483647\], got 1\.5"):
        PlantConfig(noise_seed=1.5)
    assert not SensorModel().active and SensorModel(q_resolution=1e-4).active


NOISE = {"plant.q_noise": 1e-4, "plant.qd_noise": 5e-2, "plant.noise_seed": 1}
NOISY_IV = {**NOISE, "controller.estimator": "iv", "controller.velocity_filter": 200.0}


def _error(r):
    return np.sqrt(sum((r[f"plant.p[{i}]"] - r[f"trajectory.p_ref[{i}]"]) ** 2 for i in (1, 2, 3)))


def test_noise_is_the_same_bits_through_the_fmus(fmus):
    from cosim.master import CoSimulation
    from arm_app.systems import RECORD, scenario_system

    sc = build_scenario("exp2-estimation", "mass", {**NOISY_IV, "plant.q_resolution": 2 * math.pi / 2 ** 20,
                                                    "t_end": 0.5})
    r = CoSimulation(scenario_system(sc), sc.h, "gauss-seidel", record=RECORD).run(sc.t_end)
    d = simulate_direct(sc)
    for name in d.dtype.names:
        assert np.array_equal(r[name], d[name]), name
    clean = simulate_direct(build_scenario("exp2-estimation", "mass", {"t_end": 0.5}))
    assert np.abs(d["plant.qd[2]"] - clean["plant.qd[2]"]).max() > 0.1     # the noise is there


def test_estimator_and_law_under_noise_beat_the_joint_pid():
    """q noise 1e-4 rad, qd noise 5e-2 rad/s: the IV estimate's mean is within 1 % of 20 kg (the gradient
    estimator's is biased upwards by the noise both sides of its regression share), and with the law's
    complementary velocity filter the error after 3 s stays below 1 mm; the joint PID's is several mm."""
    out = {}
    for label, ov in (("iv", NOISY_IV), ("gradient", NOISE), ("pid", {**NOISE, "controller": "joint-pid"})):
        sc = build_scenario("exp2-estimation", "mass", ov)
        r = simulate_direct(sc)
        t, e = r["time"], _error(r)
        m = replay_payload_estimate(sc, r) if label != "pid" else None
        out[label] = (None if m is None else m[t >= 1.0].mean(), e[t >= 3.0 - 1e-12].max())
    assert abs(out["iv"][0] - 20.0) < 0.2 and out["iv"][1] < 1e-3
    assert out["gradient"][0] - 20.0 > 0.4
    assert out["pid"][1] > 5 * out["iv"][1]
