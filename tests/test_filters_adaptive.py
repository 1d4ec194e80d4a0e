"""Process noise switched by the innovations' χ² test: quiet on a consistent filter, switched at
a change, bad arguments refused."""

import numpy as np
import pytest

from controllers.filters import ExtendedKalmanFilter
from controllers.filters.adaptive import InnovationTriggeredNoise

# A stable two-state linear-Gaussian system, both states measured.
F = np.array([[0.95, 0.1], [0.0, 0.9]])
Q_TRUE = np.diag([0.04**2, 0.1**2])
R = np.diag([0.02**2, 0.05**2])
P0 = 0.1 * np.eye(2)


def kalman(Q):
    return ExtendedKalmanFilter(
        lambda X, u: X @ F.T,
        lambda X: X,
        Q,
        R,
        np.zeros(2),
        P0,
        jacobians=(lambda x, u: F, lambda x: np.eye(2)),
    )


def measurements(seed, steps, jump_at=None, jump=(0.0, 0.0)):
    """Measurements of the system from x0 ~ N(0, P0); the state jumps by ``jump`` before step
    ``jump_at``."""
    rng = np.random.default_rng(seed)
    x = rng.multivariate_normal(np.zeros(2), P0)
    out = [x + rng.multivariate_normal(np.zeros(2), R)]
    for k in range(1, steps):
        x = F @ x + rng.multivariate_normal(np.zeros(2), Q_TRUE)
        if k == jump_at:
            x = x + np.asarray(jump)
        out.append(x + rng.multivariate_normal(np.zeros(2), R))
    return out


def run(filt, zs):
    for k, z in enumerate(zs):
        if k:
            filt.predict(None)
        filt.update(z)
    return filt


def _alarmed_runs(Q, runs=60):
    return sum(
        run(
            InnovationTriggeredNoise(kalman(Q), Q, 100 * Q_TRUE, window=5), measurements(seed, 300)
        ).alarmed
        for seed in range(runs)
    )


def test_a_consistent_filter_rarely_alarms_an_overconfident_one_always():
    """With the true Q and a false-alarm probability of 1e-4 per update, 300 updates alarm in at
    most 3 % of runs (the union bound); 2 of 60 runs are allowed (1 alarms). With a Q ten times
    too small every run alarms."""
    assert _alarmed_runs(Q_TRUE) <= 2
    assert _alarmed_runs(Q_TRUE / 10) == 60


def test_a_jump_switches_the_noise_and_opens_the_covariance():
    extra = np.diag([0.5, 0.5])
    filt = InnovationTriggeredNoise(
        kalman(Q_TRUE), Q_TRUE, 100 * Q_TRUE, window=5, alarm_covariance=extra
    )
    zs = measurements(1, 200, jump_at=150, jump=(1.0, 0.0))  # 25 standard deviations
    run(filt, zs[:150])
    assert not filt.alarmed
    np.testing.assert_array_equal(filt.Q, Q_TRUE)
    before = filt.P.copy()
    filt.predict(None)
    filt.update(zs[150])
    assert filt.alarm_update == 150
    np.testing.assert_array_equal(filt.Q, 100 * Q_TRUE)
    assert np.all(np.diag(filt.P) > np.diag(before) + 0.4)
    # Latched: the alarm does not move or undo itself.
    run(filt, zs[151:])
    assert filt.alarm_update == 150 and np.array_equal(filt.Q, 100 * Q_TRUE)


def test_before_the_alarm_it_is_the_filter_it_wraps():
    zs = measurements(2, 100)
    plain, wrapped = (
        kalman(Q_TRUE),
        InnovationTriggeredNoise(kalman(10 * Q_TRUE), Q_TRUE, 100 * Q_TRUE, window=5),
    )
    # A start set on the wrapper is the wrapped filter's.
    plain.x = wrapped.x = np.array([0.3, -0.1])
    assert wrapped.filter.x is wrapped.x
    run(plain, zs)
    run(wrapped, zs)
    assert not wrapped.alarmed
    np.testing.assert_array_equal(wrapped.x, plain.x)
    np.testing.assert_array_equal(wrapped.P, plain.P)
    assert wrapped.nis == plain.nis and wrapped.stats.updates == plain.stats.updates == 100
    assert wrapped.window_channels == 10
    assert wrapped.threshold(10) == pytest.approx(35.56, abs=0.01)  # χ²(10) at 1 - 1e-4


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"window": 0}, ValueError, "window"),
        ({"window": 2.5}, ValueError, "window"),
        ({"false_alarm": 1.0}, ValueError, "false_alarm"),
        ({"alarm_covariance": np.eye(3)}, ValueError, "alarm_covariance"),
        ({"alarm_covariance": -np.eye(2)}, ValueError, "alarm_covariance"),
        ({"Q_alert": np.eye(3)}, ValueError, "Q"),
        ({"filt": "ekf"}, TypeError, "KalmanFilterBase"),
    ],
)
def test_bad_arguments_raise(kwargs, error, message):
    arguments = {"filt": kalman(Q_TRUE), "Q_quiet": Q_TRUE, "Q_alert": Q_TRUE, "window": 5}
    with pytest.raises(error, match=message):
        InnovationTriggeredNoise(**{**arguments, **kwargs})
