"""Numerical robustness (precise sensors, badly scaled states) and statistical consistency."""

import numpy as np
import pytest
from scipy.linalg import solve_triangular
from scipy.stats import chi2

from controllers.filters import ExtendedKalmanFilter, SquareRootUKF, UnscentedKalmanFilter

# -- stress: units spanning 1e-3..1e3, sensors 1e-7 of the state scale ---------------------------
SCALE = np.array([1e-3, 1.0, 1e3])
MEASURED = [0, 2]
_COS, _SIN = np.cos(0.1), np.sin(0.1)


def _stress_fx(X, u):
    """An oscillator driving a leaky third state, written in unit-free variables."""
    xi = X / SCALE
    out = np.empty_like(xi)
    out[..., 0] = _COS * xi[..., 0] + _SIN * xi[..., 1]
    out[..., 1] = -_SIN * xi[..., 0] + _COS * xi[..., 1]
    out[..., 2] = 0.99 * xi[..., 2] + 0.1 * xi[..., 0] + 0.02 * np.sin(xi[..., 1])
    return out * SCALE


def _stress_hx(X):
    return X[..., MEASURED]


STRESS_Q = np.diag(SCALE**2)
PRECISION = 1e-7  # sensor standard deviation relative to the unit of its state
STRESS_X0 = np.array([1.0, 0.0, 0.5]) * SCALE
STRESS_P0 = np.diag((0.1 * SCALE) ** 2)


def _stress_R(precision):
    return np.diag((precision * SCALE[MEASURED]) ** 2)


def _stress_data(steps, seed=1, precision=PRECISION):
    rng = np.random.default_rng(seed)
    process = rng.normal(size=(steps, 3)) * SCALE
    sensor = rng.normal(size=(steps, 2)) * precision * SCALE[MEASURED]
    x = STRESS_X0 + 0.1 * SCALE * rng.normal(size=3)
    truth, measurements = np.empty((steps, 3)), np.empty((steps, 2))
    for k in range(steps):
        x = _stress_fx(x, None) + process[k]
        truth[k] = x
        measurements[k] = _stress_hx(x) + sensor[k]
    return truth, measurements


def _stress_filter(filter_class, precision=PRECISION):
    return filter_class(
        _stress_fx, _stress_hx, STRESS_Q, _stress_R(precision), STRESS_X0, STRESS_P0
    )


@pytest.mark.slow
def test_square_root_keeps_a_valid_factor_for_1e5_steps():
    steps, every = 100_000, 10
    truth, measurements = _stress_data(steps)
    sr = _stress_filter(SquareRootUKF)
    nees = []
    for k in range(steps):
        sr.predict()
        sr.update(measurements[k])
        # Fails on a zero, negative or NaN diagonal: a valid factor has a positive one.
        assert sr.S.diagonal().min() > 0.0, f"factor lost at step {k}"
        if k % every == 0:
            whitened = solve_triangular(sr.S, sr.x - truth[k], lower=True)
            nees.append(whitened @ whitened)
    assert np.isfinite(sr.S).all() and np.array_equal(sr.S, np.tril(sr.S))
    assert sr.stats.fallbacks == 0 and sr.stats.updates == steps
    # Still a consistent estimator after 1e5 steps: the mean NEES of 3 states is about 3.
    assert 2.7 < np.mean(nees) < 3.3


def test_filterpy_ukf_loses_positive_definiteness_on_the_same_problem():
    filterpy = pytest.importorskip("filterpy.kalman")
    _, measurements = _stress_data(100)
    points = filterpy.MerweScaledSigmaPoints(3, 1.0, 2.0, 0.0)
    ukf = filterpy.UnscentedKalmanFilter(
        3, 2, 1.0, hx=_stress_hx, fx=lambda x, dt: _stress_fx(x, None), points=points
    )
    ukf.x, ukf.P, ukf.Q, ukf.R = STRESS_X0.copy(), STRESS_P0.copy(), STRESS_Q, _stress_R(PRECISION)
    with pytest.raises(np.linalg.LinAlgError, match="not positive definite"):
        for z in measurements:
            ukf.predict()
            ukf.update(z)


def test_covariance_form_ukf_loses_positive_definiteness_with_more_precise_sensors():
    """Our UKF takes exact sigma offsets and symmetrises P: it survives 1e-7, not 1e-8."""
    _, measurements = _stress_data(5_000, precision=1e-8)
    ukf = _stress_filter(UnscentedKalmanFilter, precision=1e-8)
    sr = _stress_filter(SquareRootUKF, precision=1e-8)
    for z in measurements:
        ukf.predict()
        ukf.update(z)
        sr.predict()
        sr.update(z)
    assert ukf.stats.covariance_repairs > 100
    assert sr.stats.fallbacks == 0 and np.all(np.diagonal(sr.S) > 0)


# -- consistency: ANEES and ANIS in their chi-square bands ----------------------------------------
RADAR_DT = 1.0
RADAR_F = np.array([[1, 0, RADAR_DT, 0], [0, 1, 0, RADAR_DT], [0, 0, 1, 0], [0, 0, 0, 1.0]])
_G = np.array([[RADAR_DT**2 / 2, 0], [0, RADAR_DT**2 / 2], [RADAR_DT, 0], [0, RADAR_DT]])
RADAR_Q = 0.05 * _G @ _G.T
RADAR_R = np.diag([2.0**2, 0.01**2])
RADAR_X0 = np.array([300.0, 200.0, 2.0, 1.0])
RADAR_P0 = np.diag([25.0, 25.0, 0.25, 0.25])


def _radar_fx(X, u):
    return X @ RADAR_F.T


def _radar_hx(X):
    """Range and bearing from a radar at the origin."""
    X = np.asarray(X)
    return np.stack([np.hypot(X[..., 0], X[..., 1]), np.arctan2(X[..., 1], X[..., 0])], axis=-1)


def _monte_carlo(make, runs=100, steps=80, seed=5):
    """NEES and NIS of every run and step, shape (runs, steps)."""
    rng = np.random.default_rng(seed)
    nees, nis = np.empty((runs, steps)), np.empty((runs, steps))
    for r in range(runs):
        x = rng.multivariate_normal(RADAR_X0, RADAR_P0)
        filt = make()
        for k in range(steps):
            x = _radar_fx(x, None) + rng.multivariate_normal(np.zeros(4), RADAR_Q)
            z = _radar_hx(x) + rng.normal(size=2) * np.sqrt(np.diag(RADAR_R))
            filt.predict()
            filt.update(z)
            error = filt.x - x
            nees[r, k] = error @ np.linalg.solve(filt.P, error)
            nis[r, k] = filt.nis
    return nees, nis


def _fraction_in_band(values, dof):
    """Fraction of steps whose Monte Carlo average lies in the two-sided 95% chi-square band."""
    runs = values.shape[0]
    low, high = chi2.ppf([0.025, 0.975], runs * dof) / runs
    average = values.mean(axis=0)
    return np.mean((average >= low) & (average <= high))


def _radar_filter(filter_class, q_factor=1.0):
    return lambda: filter_class(
        _radar_fx, _radar_hx, q_factor * RADAR_Q, RADAR_R, RADAR_X0, RADAR_P0
    )


@pytest.mark.parametrize("filter_class", [SquareRootUKF, ExtendedKalmanFilter])
def test_anees_and_anis_lie_in_their_chi_square_bands(filter_class):
    nees, nis = _monte_carlo(_radar_filter(filter_class))
    assert _fraction_in_band(nees, 4) >= 0.85
    assert _fraction_in_band(nis, 2) >= 0.85


def test_anees_band_detects_a_mistuned_filter():
    nees, _ = _monte_carlo(_radar_filter(SquareRootUKF, q_factor=0.01))
    assert _fraction_in_band(nees, 4) < 0.5
