import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from haptwin.control.config import KalmanNoise
from haptwin.control.laws.torque_filter import (
    TorqueKalmanFilter,
    bandwidth_hz,
    calibrate,
    reference_filter,
)
from haptwin.errors import ConfigError

DT = 0.001
NOISE = KalmanNoise(
    process=tuple(np.linspace(500, 3000, 7)), measurement=tuple(np.linspace(0.002, 0.02, 7))
)


def signal(n=3000, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n)[:, None] * DT
    clean = np.sin(2 * np.pi * np.array([0.5, 1, 1.5, 2, 0.7, 0.3, 1.1]) * t) * 3
    return clean, clean + rng.normal(0, 0.1, clean.shape)


def filterpy_by_hand(z, p0):
    """filterpy's KalmanFilter with F, H, Q, R written out here, independently of the module."""
    kf = KalmanFilter(dim_x=14, dim_z=7)
    kf.F = np.block([[np.eye(7), DT * np.eye(7)], [np.zeros((7, 7)), np.eye(7)]])
    kf.H = np.hstack([np.eye(7), np.zeros((7, 7))])
    s = np.diag(NOISE.process)
    kf.Q = np.block([[s * DT**3 / 3, s * DT**2 / 2], [s * DT**2 / 2, s * DT]])
    kf.R = np.diag(NOISE.measurement)
    kf.x = np.concatenate([z[0], np.zeros(7)]).reshape(-1, 1)
    kf.P = p0.copy()
    out = []
    for zz in z:
        kf.predict()  # eq. 4
        kf.update(zz)  # eq. 5
        out.append(kf.x[:7, 0].copy())
    return np.array(out)


def run(filt, z):
    filt.reset(z[0])
    return np.array([filt.update(zz).copy() for zz in z])


def test_steady_gain_filter_equals_filterpy_started_at_the_converged_covariance():
    _, z = signal()
    ours = TorqueKalmanFilter(NOISE, DT)
    expected = filterpy_by_hand(z, ours.posterior_covariance)
    np.testing.assert_allclose(run(ours, z), expected, atol=1e-9)


def test_filterpy_from_a_wide_prior_converges_to_the_steady_gain_filter():
    _, z = signal()
    reference = filterpy_by_hand(z, np.eye(14) * 10.0)
    ours = run(TorqueKalmanFilter(NOISE, DT), z)
    assert np.max(np.abs(reference[:20] - ours[:20])) > 1e-3  # they do start apart
    np.testing.assert_allclose(reference[-1000:], ours[-1000:], atol=1e-6)


def test_module_reference_filter_is_the_same_filterpy_setup():
    _, z = signal(500)
    kf = reference_filter(NOISE, DT, z[0])
    ours = TorqueKalmanFilter(NOISE, DT)
    np.testing.assert_allclose(
        kf.F, np.block([[np.eye(7), DT * np.eye(7)], [np.zeros((7, 7)), np.eye(7)]])
    )
    np.testing.assert_allclose(
        filterpy_by_hand(z, ours.posterior_covariance), run(ours, z), atol=1e-9
    )


def test_filter_removes_noise_and_tracks_the_signal():
    clean, z = signal()
    out = run(
        TorqueKalmanFilter(KalmanNoise(process=(1600.0,) * 7, measurement=(0.01,) * 7), DT), z
    )
    raw_error = np.std(z[500:] - clean[500:])
    filtered_error = np.std(out[500:] - clean[500:])
    assert filtered_error < 0.5 * raw_error


def test_a_non_finite_sample_is_skipped():
    filt = TorqueKalmanFilter(NOISE, DT)
    filt.reset(np.ones(7))
    filt.update(np.full(7, np.nan))
    assert np.all(np.isfinite(filt.state))


def test_calibration_recovers_the_sensor_noise_and_the_bandwidth():
    rng = np.random.default_rng(3)
    sigma = np.array([0.05, 0.08, 0.1, 0.08, 0.03, 0.05, 0.02])
    t = np.arange(2000)[:, None] * DT
    samples = 2.0 + 0.3 * np.sin(2 * np.pi * 0.5 * t) + rng.normal(0, 1, (2000, 7)) * sigma
    noise = calibrate(samples, DT, bandwidth=20.0)
    np.testing.assert_allclose(np.sqrt(noise.measurement), sigma, rtol=0.08)
    np.testing.assert_allclose(bandwidth_hz(noise, DT), 20.0, rtol=1e-9)


@pytest.mark.parametrize(
    "samples", [np.zeros((50, 7)), np.zeros((500, 6)), np.full((500, 7), np.nan)]
)
def test_calibration_rejects_bad_samples(samples):
    with pytest.raises(ConfigError, match="calibration"):
        calibrate(samples, DT)


@pytest.mark.parametrize("seed", range(4))
def test_the_doubling_solution_per_joint_is_scipy_s_riccati_solution_of_the_whole_filter(seed):
    import scipy.linalg

    from haptwin.control.laws.torque_filter import (
        measurement_covariance,
        observation,
        process_covariance,
        steady_state,
        transition,
    )

    rng = np.random.default_rng(seed)
    density, variance = rng.uniform(1.0, 5000.0, 7), rng.uniform(1e-5, 0.1, 7)
    noise = KalmanNoise(process=tuple(density), measurement=tuple(variance))
    expected = scipy.linalg.solve_discrete_are(
        transition(DT).T,
        observation().T,
        process_covariance(density, DT),
        measurement_covariance(variance),
    )
    _, prior, _ = steady_state(noise, DT)
    assert np.allclose(prior, expected, rtol=1e-9, atol=0.0)
    off = np.ones((14, 14), bool)
    for j in range(7):
        off[np.ix_([j, j + 7], [j, j + 7])] = False
    assert np.all(prior[off] == 0.0)  # the joints do not interact
