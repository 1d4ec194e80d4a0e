"""Joint state and parameter estimation: random walk and forgetting on the parameter block."""

import numpy as np
import pytest

from controllers.filters import (
    ExtendedKalmanFilter,
    SquareRootUKF,
    UnscentedKalmanFilter,
    augment_with_parameters,
)

FAULT_STEP, STEPS = 200, 400
GAIN_BEFORE, GAIN_AFTER = 1.0, 0.4


def _plant(X, u, theta):
    """Two-state plant whose input gain theta[0] is the fault parameter."""
    X, theta = np.asarray(X), np.asarray(theta)
    out = np.empty(np.broadcast_shapes(X.shape, theta.shape[:-1] + (2,)), dtype=X.dtype)
    out[..., 0] = X[..., 0] + 0.1 * X[..., 1]
    out[..., 1] = 0.9 * X[..., 1] - 0.1 * np.sin(X[..., 0]) + 0.1 * theta[..., 0] * u[0]
    return out


def _sensor(X, theta):
    return np.asarray(X)[..., :1]


def _fault_run(filter_class, **augment):
    rng = np.random.default_rng(2)
    model = augment_with_parameters(
        _plant, _sensor, 1e-6 * np.eye(2), np.zeros(2), 0.01 * np.eye(2), [0.7], [[0.25]], **augment
    )
    R = np.array([[1e-4]])
    filt = model.make_filter(filter_class, R)
    x = np.zeros(2)
    estimates = np.empty(STEPS)
    for k in range(STEPS):
        gain = GAIN_BEFORE if k < FAULT_STEP else GAIN_AFTER
        u = np.array([np.sin(0.3 * k) + np.sign(np.sin(0.05 * k))])
        x = _plant(x, u, np.array([gain])) + 1e-3 * rng.normal(size=2)
        filt.predict(u)
        filt.update(_sensor(x, None) + 1e-2 * rng.normal(size=1))
        estimates[k] = model.params(filt.x)[0]
    assert filt.stats.fallbacks == 0
    return estimates


@pytest.mark.parametrize(
    "augment", [dict(Q_theta=[[1e-4]]), dict(forgetting=0.97)], ids=["random-walk", "forgetting"]
)
def test_fault_gain_is_estimated_before_and_after_the_fault(augment):
    estimates = _fault_run(SquareRootUKF, **augment)
    assert abs(estimates[FAULT_STEP - 1] - GAIN_BEFORE) < 0.1
    assert np.all(np.abs(estimates[-50:] - GAIN_AFTER) < 0.1)


def test_constant_parameter_model_does_not_track_the_fault():
    """Without random walk or forgetting the parameter variance collapses: the fault is missed."""
    estimates = _fault_run(SquareRootUKF)
    assert abs(estimates[FAULT_STEP - 1] - GAIN_BEFORE) < 0.1
    assert abs(estimates[-1] - GAIN_AFTER) > 0.2


@pytest.mark.parametrize(
    "filter_class", [SquareRootUKF, UnscentedKalmanFilter, ExtendedKalmanFilter]
)
def test_forgetting_divides_the_parameter_block_by_lambda(filter_class):
    """Linear model x⁺ = 0.8 x + θ: P⁻ = F (P with P_θθ / λ) Fᵀ + Q exactly."""
    lam = 0.9
    model = augment_with_parameters(
        lambda X, u, theta: 0.8 * X + theta,
        lambda X, theta: X,
        np.array([[0.01]]),
        [1.0],
        [[0.5]],
        [0.2],
        [[0.3]],
        Q_theta=[[0.02]],
        forgetting=lam,
    )
    filt = model.make_filter(filter_class, np.array([[0.1]]))
    filt.update(np.array([1.3]))
    P = filt.P.copy()
    filt.predict()
    F = np.array([[0.8, 1.0], [0.0, 1.0]])
    inflated = P.copy()
    inflated[1, 1] /= lam
    np.testing.assert_allclose(filt.P, F @ inflated @ F.T + model.Q, rtol=1e-12)
    assert model.states(filt.x).shape == (1,) and model.params(filt.x).shape == (1,)


def test_augment_rejects_inconsistent_shapes():
    with pytest.raises(ValueError, match="^Q_theta"):
        augment_with_parameters(
            _plant, _sensor, np.eye(2), np.zeros(2), np.eye(2), [1.0], [[1.0]], Q_theta=np.eye(2)
        )
    with pytest.raises(ValueError, match="^P0"):
        augment_with_parameters(_plant, _sensor, np.eye(2), np.zeros(2), np.eye(3), [1.0], [[1.0]])
    model = augment_with_parameters(
        _plant, _sensor, np.eye(2), np.zeros(2), np.eye(2), [1.0], [[1.0]]
    )
    with pytest.raises(ValueError, match="^forgetting factor"):
        SquareRootUKF(
            model.fx, model.hx, model.Q, [[1.0]], model.x0, model.P0, forgetting=([2], 1.5)
        )
