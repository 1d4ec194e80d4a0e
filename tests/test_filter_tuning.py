"""Process-noise tuning: the innovations' likelihood against the joint Gaussian, and a tuning
that recovers a known Q and gives consistent filters on held-out data."""

import numpy as np
import pytest
import scipy.stats

from controllers.filters import ExtendedKalmanFilter, FilterDivergence, SquareRootUKF
from controllers.filters.tuning import (
    TrainingRecord,
    innovation_summary,
    scaled_covariance,
    tune_process_noise,
)

# A coupled, stable two-state linear-Gaussian system, both states measured.
F = np.array([[0.95, 0.1], [0.0, 0.9]])
H = np.eye(2)
Q_TRUE = np.diag([0.04**2, 0.1**2])
R = np.diag([0.02**2, 0.05**2])
X0, P0 = np.zeros(2), 0.1 * np.eye(2)
Q_START = np.diag([0.01**2, 0.01**2])  # 16 and 100 times too small
GROUPS = [[0], [1]]


def fx(X, u):
    return X @ F.T


def hx(X):
    return X @ H.T


def ekf(Q):
    """The EKF with the exact Jacobians: on a linear model, the Kalman filter."""
    return ExtendedKalmanFilter(fx, hx, Q, R, X0, P0, jacobians=(lambda x, u: F, lambda x: H))


def simulate(seed, steps):
    """A record drawn from the model (x0 ~ N(X0, P0)) and its true states."""
    rng = np.random.default_rng(seed)
    x = rng.multivariate_normal(X0, P0)
    w = rng.multivariate_normal(np.zeros(2), Q_TRUE, size=steps)
    v = rng.multivariate_normal(np.zeros(2), R, size=steps + 1)
    states = [x]
    for k in range(steps):
        states.append(F @ states[-1] + w[k])
    states = np.array(states)
    return TrainingRecord([None] * steps, states @ H.T + v), states


def test_innovation_likelihood_is_the_joint_gaussian_density_of_the_measurements():
    """Prediction-error decomposition: Σ log N(ν_k; 0, S_k) = log N(z_0..z_T; mean, cov) with the
    stacked mean and covariance written from F, H, Q, R and the prior."""
    steps = 6
    record, _ = simulate(0, steps)
    Q = 0.5 * Q_TRUE
    covariances = [P0]
    for _ in range(steps):
        covariances.append(F @ covariances[-1] @ F.T + Q)
    joint = np.zeros((2 * (steps + 1),) * 2)
    for j in range(steps + 1):
        for k in range(j, steps + 1):
            cross = H @ np.linalg.matrix_power(F, k - j) @ covariances[j] @ H.T
            joint[2 * k : 2 * k + 2, 2 * j : 2 * j + 2] = cross
            joint[2 * j : 2 * j + 2, 2 * k : 2 * k + 2] = cross.T
        joint[2 * j : 2 * j + 2, 2 * j : 2 * j + 2] += R
    mean = np.concatenate([H @ np.linalg.matrix_power(F, k) @ X0 for k in range(steps + 1)])
    expected = scipy.stats.multivariate_normal(mean, joint).logpdf(record.measurements.ravel())
    for make in (ekf, lambda Q: SquareRootUKF(fx, hx, Q, R, X0, P0)):
        summary = innovation_summary(make(Q), record)
        assert summary.log_likelihood == pytest.approx(expected, rel=1e-10)
        assert summary.updates == steps + 1 and summary.channels == 2 * (steps + 1)


def test_missing_channels_enter_the_likelihood_with_their_own_dimension():
    record, _ = simulate(1, 20)
    z = record.measurements.copy()
    z[1::2, 1] = np.nan  # second channel at half the steps
    z[4] = np.nan  # no update at all
    filt = ExtendedKalmanFilter(
        fx, hx, Q_TRUE, R, X0, P0, jacobians=(lambda x, u: F, lambda x: H), missing="skip"
    )
    summary = innovation_summary(filt, TrainingRecord(record.inputs, z))
    assert summary.updates == 20
    assert summary.channels == 2 * 21 - 10 - 2


@pytest.fixture(scope="module")
def tuned():
    training = [simulate(seed, 400)[0] for seed in (10, 11, 12)]
    return tune_process_noise(ekf, training, Q_START, GROUPS, standard_errors=True)


def test_maximum_likelihood_recovers_the_true_process_noise(tuned):
    """Three records of 400 steps. Over 8 independent training sets the log of q̂/q spread by
    0.06 (position) and 0.02 (velocity) about a mean within 0.02 of zero: 0.2 (20 %) is more
    than 3 of those spreads. The truth must also lie within 3 of the reported standard errors,
    which are about 0.055 here."""
    assert tuned.success and tuned.status == 0, tuned.message
    assert tuned.failed_evaluations == 0 and not tuned.at_bound.any()
    log_ratio = np.log(np.diag(tuned.Q) / np.diag(Q_TRUE))
    assert np.all(np.abs(log_ratio) < 0.2), log_ratio
    assert tuned.standard_errors is not None
    assert np.all(tuned.standard_errors < 0.1), tuned.standard_errors
    assert np.all(np.abs(log_ratio) < 3.0 * tuned.standard_errors)
    np.testing.assert_allclose(tuned.Q, scaled_covariance(Q_START, GROUPS, tuned.log_scales))
    np.testing.assert_allclose(tuned.std_scales**2, np.diag(tuned.Q) / np.diag(Q_START))


def _consistency(Q, seeds, steps=300):
    """Per-step Monte Carlo averages of NEES / n and NIS / m over held-out seeds."""
    nees, nis = np.zeros((len(seeds), steps + 1)), np.zeros((len(seeds), steps + 1))
    for i, seed in enumerate(seeds):
        record, states = simulate(seed, steps)
        filt = ekf(Q)
        for k, z in enumerate(record.measurements):
            if k:
                filt.predict(None)
            filt.update(z)
            e = filt.x - states[k]
            nees[i, k] = e @ np.linalg.solve(filt.P, e) / 2
            nis[i, k] = filt.nis / 2
    return nees.mean(axis=0), nis.mean(axis=0)


def test_tuned_filter_is_consistent_on_held_out_seeds_and_the_start_is_not(tuned):
    """20 held-out seeds: the per-step ANEES and ANIS lie in their two-sided 95 % χ² band
    (20 x 2 degrees of freedom) at about 95 % of the steps (at least 90 % asked: the steps
    are correlated), and their time averages inside the band. With the starting Q the filter
    is overconfident: outside."""
    seeds = range(100, 120)
    dof = 2 * len(seeds)
    low, high = (scipy.stats.chi2.ppf(q, dof) / dof for q in (0.025, 0.975))
    for average in _consistency(tuned.Q, seeds):
        inside = (average >= low) & (average <= high)
        assert inside.mean() >= 0.9, inside.mean()
        assert low <= average.mean() <= high
    nees_start, _ = _consistency(Q_START, seeds)
    assert nees_start.mean() > high


def test_nis_matching_fits_one_common_scale():
    training = [simulate(seed, 300)[0] for seed in (20, 21)]
    result = tune_process_noise(ekf, training, Q_START, [[0, 1]], criterion="nis")
    assert result.success, result.message
    assert result.summary.anis == pytest.approx(1.0, abs=0.01)
    with pytest.raises(ValueError, match="one scale"):
        tune_process_noise(ekf, training, Q_START, GROUPS, criterion="nis")


# A constant-velocity track with only the position measured: the velocity's noise hardly shows
# in the innovations' covariance but sets the velocity's error.
F_TRACK = np.array([[1.0, 0.1], [0.0, 1.0]])
H_TRACK = np.array([[1.0, 0.0]])
Q_TRACK = np.diag([0.001**2, 0.05**2])
R_TRACK = np.array([[0.1**2]])
P0_TRACK = np.diag([0.1**2, 0.1**2])


def track_filter(Q, x0=(0.0, 0.0)):
    return ExtendedKalmanFilter(
        lambda X, u: X @ F_TRACK.T,
        lambda X: X @ H_TRACK.T,
        Q,
        R_TRACK,
        np.asarray(x0, dtype=float),
        P0_TRACK,
        jacobians=(lambda x, u: F_TRACK, lambda x: H_TRACK),
    )


def track_record(seed, steps=400):
    """A simulated track with its true states (x0 ~ N(0, P0_TRACK))."""
    rng = np.random.default_rng(seed)
    states = [rng.multivariate_normal(np.zeros(2), P0_TRACK)]
    for _ in range(steps):
        states.append(F_TRACK @ states[-1] + rng.multivariate_normal(np.zeros(2), Q_TRACK))
    states = np.array(states)
    z = states @ H_TRACK.T + rng.normal(0.0, 0.1, (steps + 1, 1))
    return TrainingRecord([None] * steps, z, truth=states)


def test_nees_matching_recovers_the_scale_of_the_true_process_noise():
    """Q0 = Q_TRACK / 9, three simulated records of 400 steps with their truth. Over 8
    independent training sets the log of q̂/q spread by 0.09 about a mean of 0.04: 0.35 is
    more than 3 of those spreads. The start is overconfident."""
    training = [track_record(seed) for seed in (100, 101, 102)]
    result = tune_process_noise(
        track_filter, training, Q_TRACK / 9, [[0, 1]], criterion="nees", nees_states=[0, 1]
    )
    assert result.success, result.message
    assert result.summary.anees == pytest.approx(1.0, abs=0.01)
    assert np.all(np.abs(np.log(np.diag(result.Q) / np.diag(Q_TRACK))) < 0.35)
    start = sum(
        (innovation_summary(track_filter(Q_TRACK / 9), r, [0, 1]) for r in training[1:]),
        innovation_summary(track_filter(Q_TRACK / 9), training[0], [0, 1]),
    )
    assert start.anees > 1.5


def test_diverging_runs_are_counted_and_the_search_moves_away():
    """A filter that cannot run with a large Q (its model fails) scores +inf there."""
    training = [simulate(30, 100)[0]]

    def fragile(Q):
        def failing_fx(X, u):
            if Q[0, 0] > 4.0 * Q_TRUE[0, 0]:
                raise FilterDivergence("model outside its domain")
            return fx(X, u)

        return ExtendedKalmanFilter(
            failing_fx, hx, Q, R, X0, P0, jacobians=(lambda x, u: F, lambda x: H)
        )

    result = tune_process_noise(fragile, training, Q_START, [[0]], x0=[5.0])
    assert result.failed_evaluations > 0
    assert "diverged" in result.message
    assert result.success and np.isfinite(result.fun)
    assert result.Q[0, 0] <= 4.0 * Q_TRUE[0, 0]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"groups": [[0], [0]]}, "disjoint"),
        ({"groups": [[2]]}, "disjoint"),
        ({"criterion": "aic"}, "criterion"),
        ({"bounds": (1.0, -1.0)}, "bounds"),
        ({"x0": [0.0]}, "x0"),
    ],
)
def test_bad_arguments_raise(kwargs, message):
    arguments = {"groups": GROUPS, **kwargs}
    with pytest.raises(ValueError, match=message):
        tune_process_noise(ekf, [simulate(0, 5)[0]], Q_START, **arguments)


def test_the_nees_criterion_needs_states_and_truth():
    with_truth, without = track_record(0, 5), simulate(0, 5)[0]
    with pytest.raises(ValueError, match="nees_states"):
        tune_process_noise(track_filter, [with_truth], Q_TRACK, [[0, 1]], criterion="nees")
    with pytest.raises(ValueError, match="truth"):
        tune_process_noise(ekf, [without], Q_START, [[0, 1]], criterion="nees", nees_states=[0])
    with pytest.raises(ValueError, match="one scale"):
        tune_process_noise(
            track_filter, [with_truth], Q_TRACK, [[0], [1]], criterion="nees", nees_states=[0]
        )


def test_a_records_initial_estimate_is_where_its_filter_starts():
    """The same record run by a filter built at X0 with the record's initial estimate, and by
    one built at that estimate: the same likelihood, NIS and NEES."""
    record = track_record(3, 50)
    start = np.array([0.3, -0.2])
    moved = TrainingRecord(record.inputs, record.measurements, record.truth, start)
    built_there = track_filter(Q_TRACK, start)
    expected = innovation_summary(built_there, record, [0, 1])
    summary = innovation_summary(track_filter(Q_TRACK), moved, [0, 1])
    assert summary == expected
