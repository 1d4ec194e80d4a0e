"""The SR-UKF's fused time and measurement updates against the step-by-step reference path.

With the default mean (weighted sum) and residual (subtraction) the SR-UKF runs its time update
after ``fx`` and its measurement update after ``hx`` as one compiled call each
(``mean_and_tria`` and ``update_tail`` of :mod:`controllers.filters.kernels`).
The same filter given the same mean and residual as other Python functions takes the reference
path (numpy, LAPACK and the single-purpose kernels); both must agree to rounding over a run, and
the fused update must still hand a singular innovation to the pseudo-inverse path and count it.
Also checked against the covariance-form UKF (a second method). Runs also under
``NUMBA_DISABLE_JIT=1``.
"""

import importlib

import numpy as np
import pytest

from controllers.filters import SquareRootUKF, UnscentedKalmanFilter, kernels

sigma_points_module = importlib.import_module("controllers.filters.sigma_points")

RTOL = 1e-12
N, M = 4, 3


def fx(X, u=None):
    """A damped nonlinear oscillator pair, one explicit step."""
    dt = 0.05
    position, rate = X[..., :2], X[..., 2:]
    acceleration = -np.sin(position) - 0.2 * rate + 0.1 * position[..., ::-1]
    return np.concatenate([position + dt * rate, rate + dt * acceleration], axis=-1)


def hx(X):
    return np.stack([np.sin(X[..., 0]), X[..., 1] * X[..., 2], X[..., 3]], axis=-1)


def _filters(**options):
    rng = np.random.default_rng(0)
    Q = np.diag(rng.uniform(1e-5, 1e-3, N))
    R = np.diag(rng.uniform(1e-3, 1e-2, M))
    x0, P0 = rng.normal(size=N) * 0.3, 0.05 * np.eye(N) + 0.01
    fused = SquareRootUKF(fx, hx, Q, R, x0, P0, **options)
    reference = SquareRootUKF(
        fx, hx, Q, R, x0, P0,
        x_mean_fn=lambda points, w: w @ points,
        z_mean_fn=lambda points, w: w @ points,
        residual_x=lambda a, b: a - b,
        residual_z=lambda a, b: a - b,
        **options,
    )  # fmt: skip
    return fused, reference, rng


def _close(ours, theirs):
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=RTOL * (np.abs(theirs).max() + 1e-300))


def test_fused_steps_agree_with_the_reference_path_over_a_run():
    fused, reference, rng = _filters()
    assert fused._fused(fused.x_mean_fn, fused.residual_x)
    assert not reference._fused(reference.x_mean_fn, reference.residual_x)
    x = np.array([0.4, -0.2, 0.0, 0.1])
    for _ in range(40):
        x = fx(x) + 1e-3 * rng.normal(size=N)
        z = hx(x) + 0.05 * rng.normal(size=M)
        for filt in (fused, reference):
            filt.predict()
        _close(fused.x, reference.x)
        _close(fused.S, reference.S)
        for filt in (fused, reference):
            filt.update(z)
        _close(fused.x, reference.x)
        _close(fused.S, reference.S)
        _close(fused.innovation, reference.innovation)
        _close(fused.innovation_cov, reference.innovation_cov)
        assert fused.nis == pytest.approx(reference.nis, rel=1e-10)
    assert fused.stats == reference.stats
    np.testing.assert_array_equal(np.triu(fused.S, 1), 0.0)


def test_fused_filter_agrees_with_the_covariance_form_ukf():
    fused, _, rng = _filters()
    rng = np.random.default_rng(1)
    plain = UnscentedKalmanFilter(fx, hx, fused.Q, fused.R, fused.x, fused.P)
    for _ in range(20):
        z = hx(fused.x) + 0.05 * rng.normal(size=M)
        for filt in (fused, plain):
            filt.predict()
            filt.update(z)
    np.testing.assert_allclose(fused.x, plain.x, rtol=0, atol=1e-10)
    np.testing.assert_allclose(fused.P, plain.P, rtol=0, atol=1e-10)


def test_update_tail_reports_a_singular_innovation_and_the_filter_counts_it():
    # hx that does not depend on the state and no measurement noise: P_zz = 0 exactly.
    zero_noise = np.zeros((M, M))
    filt = SquareRootUKF(fx, lambda X: np.zeros((X.shape[0], M)), np.eye(N) * 1e-4, zero_noise,
                         np.zeros(N), np.eye(N))  # fmt: skip
    offsets = kernels.sigma_offsets(filt.S, filt.weights.gamma)
    ok, *_ = kernels.update_tail(
        filt.x, offsets, np.zeros((2 * N + 1, M)), np.ones(M), filt.weights.mean,
        filt.weights.cov, filt._sqrt_wc, zero_noise,
    )  # fmt: skip
    assert not ok
    before = filt.x.copy()
    filt.update(np.ones(M))
    assert filt.stats.singular_innovation == 1
    np.testing.assert_array_equal(filt.x, before)  # a zero gain: nothing is learnt


def test_mean_and_tria_is_the_weighted_mean_and_the_factor_of_the_deviations():
    rng = np.random.default_rng(4)
    points = rng.normal(size=(9, N))
    fused, _, _ = _filters()
    w = fused.weights
    mean, factor = kernels.mean_and_tria(points, w.mean, fused._sqrt_wc, fused._sqrt_Q.T)
    _close(mean, w.mean @ points)
    deviations = points - w.mean @ points
    expected = (deviations.T * w.cov) @ deviations + fused.Q
    _close(factor @ factor.T, expected)


def test_sigma_points_kernel_equals_numpy_bit_for_bit():
    rng = np.random.default_rng(5)
    factor = np.tril(rng.normal(size=(N, N)))
    x = rng.normal(size=N)
    offsets, points = kernels.sigma_points(x, factor, 1.7)
    reference = sigma_points_module._sigma_offsets_numpy(factor, 1.7)
    np.testing.assert_array_equal(offsets, reference)
    np.testing.assert_array_equal(points, x + reference)
    public = sigma_points_module.sigma_offsets_and_points(x, factor, 1.7)
    np.testing.assert_array_equal(public[1], sigma_points_module.sigma_points(x, factor, 1.7))
    np.testing.assert_array_equal(public[1], points)
