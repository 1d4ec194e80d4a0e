"""FilterInTheLoop: measurement -> filter -> estimate -> wrapped policy, batched, with resets."""

import numpy as np
import pytest

from controllers.filters import SquareRootUKF
from controllers.in_the_loop import FilterInTheLoop

DT = 0.1
A = np.array([[1.0, DT], [0.0, 1.0]])
B = np.array([[0.5 * DT**2], [DT]])
Q = 1e-4 * np.eye(2)
R = np.array([[1e-2]])
X0, P0 = np.zeros(2), np.eye(2)


def _fx(X, u):
    return X @ A.T + np.asarray(u) @ B.T


def _hx(X):
    return X[..., :1]


def _make_filter():
    return SquareRootUKF(_fx, _hx, Q, R, X0, P0)


class LinearFeedback:
    """u = -K x on whatever it is given; records its inputs."""

    def __init__(self, gain):
        self.gain = np.atleast_2d(gain)
        self.inputs = []

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        self.inputs.append(np.array(observation))
        return -np.asarray(observation)[..., : self.gain.shape[1]] @ self.gain.T, state


GAIN = np.array([[3.0, 2.5]])


def _closed_loop(steps, n_envs, seed=0, resets=()):
    """Plants regulated through the wrapper; returns the wrapper, the policy and the truth."""
    rng = np.random.default_rng(seed)
    policy = LinearFeedback(GAIN)
    wrapper = FilterInTheLoop(policy, _make_filter)
    x = 3.0 * rng.normal(size=(n_envs, 2))
    truth, measurements, actions, starts = [], [], [], []
    start = np.ones(n_envs, dtype=bool)
    for k in range(steps):
        z = _hx(x) + 0.1 * rng.normal(size=(n_envs, 1))
        action, _ = wrapper.predict(z, episode_start=start)
        truth.append(x.copy())
        measurements.append(z)
        actions.append(action)
        starts.append(start)
        x = _fx(x, action) + 1e-2 * rng.normal(size=(n_envs, 2))
        start = np.array([(k + 1, i) in resets for i in range(n_envs)])
        x[start] = rng.normal(size=(start.sum(), 2))
    return wrapper, policy, np.array(truth), measurements, actions, starts


def test_matches_a_hand_written_loop_per_sub_environment():
    wrapper, policy, _, measurements, actions, _ = _closed_loop(60, n_envs=3)
    for i in range(3):
        filt = _make_filter()
        for k, z in enumerate(measurements):
            if k:
                filt.predict(actions[k - 1][i])
            filt.update(z[i])
            np.testing.assert_allclose(policy.inputs[k][i], filt.x, rtol=1e-13, atol=1e-15)
            np.testing.assert_allclose(actions[k][i], -GAIN @ filt.x, rtol=1e-13, atol=1e-15)
    np.testing.assert_array_equal(wrapper.estimates, policy.inputs[-1])


def test_closed_loop_regulates_and_estimates():
    wrapper, _, truth, *_ = _closed_loop(200, n_envs=4)
    assert np.abs(truth[-50:]).max() < 0.4 < 2.0 < np.abs(truth[0]).max()
    error = wrapper.estimates - truth[-1]
    assert np.all(np.abs(error) < 4 * np.sqrt(wrapper.variances))
    assert wrapper.stats.updates == 800 and wrapper.stats.predicts == 796


def test_episode_start_resets_only_that_sub_environment():
    wrapper, policy, _, measurements, actions, starts = _closed_loop(40, n_envs=2, resets={(25, 1)})
    assert starts[25].tolist() == [False, True]
    fresh = _make_filter()
    fresh.update(measurements[25][1])
    np.testing.assert_allclose(policy.inputs[25][1], fresh.x, rtol=1e-13)
    continued = _make_filter()
    for k in range(26):
        if k:
            continued.predict(actions[k - 1][0])
        continued.update(measurements[k][0])
    np.testing.assert_allclose(policy.inputs[25][0], continued.x, rtol=1e-13)
    # Counters of the finished episode are kept.
    assert wrapper.stats.updates == 80 and wrapper.stats.predicts == 40 - 1 + 40 - 2


def test_variance_is_appended_and_unbatched_input_gives_unbatched_action():
    policy = LinearFeedback(GAIN)
    wrapper = FilterInTheLoop(policy, _make_filter, include_variance=True)
    action, state = wrapper.predict(np.array([0.3]))
    assert action.shape == (1,) and state is None
    filt = _make_filter()
    filt.update(np.array([0.3]))
    np.testing.assert_allclose(policy.inputs[0], np.concatenate([filt.x, np.diag(filt.P)]))
    wrapper.predict(np.array([0.2]))
    filt.predict(action)
    filt.update(np.array([0.2]))
    np.testing.assert_allclose(policy.inputs[1][:2], filt.x, rtol=1e-13)


def test_bad_calls_raise():
    wrapper = FilterInTheLoop(LinearFeedback(GAIN), _make_filter)
    with pytest.raises(ValueError, match="^observation must have shape"):
        wrapper.predict(np.zeros((2, 1, 1)))
    wrapper.predict(np.zeros((2, 1)))
    with pytest.raises(ValueError, match="3 rows but the wrapper runs 2"):
        wrapper.predict(np.zeros((3, 1)))
    with pytest.raises(ValueError, match="^episode_start must have 2 entries"):
        wrapper.predict(np.zeros((2, 1)), episode_start=np.ones(3, dtype=bool))
    wrapper.reset()
    wrapper.predict(np.zeros((3, 1)))
    with pytest.raises(ValueError, match="^policy"):
        FilterInTheLoop(object(), _make_filter)


def test_runs_under_sb3_evaluate_policy_on_pendulum():
    """SB3 drives the wrapper like any policy; the estimate tracks the hidden pendulum state."""
    pytest.importorskip("stable_baselines3")
    import gymnasium as gym
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import DummyVecEnv

    dt, g = 0.05, 10.0

    def fx(X, u):
        u = np.clip(np.asarray(u, dtype=float).reshape(-1)[0], -2.0, 2.0)
        theta, rate = X[..., 0], X[..., 1]
        rate = np.clip(rate + (1.5 * g * np.sin(theta) + 3.0 * u) * dt, -8.0, 8.0)
        return np.stack([theta + rate * dt, rate], axis=-1)

    def hx(X):
        return np.stack([np.cos(X[..., 0]), np.sin(X[..., 0]), X[..., 1]], axis=-1)

    def make_filter():
        return SquareRootUKF(fx, hx, 1e-8 * np.eye(2), 1e-6 * np.eye(3), np.zeros(2), 4 * np.eye(2))

    class Damping:
        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return np.clip(-0.5 * observation[:, 1:2], -2.0, 2.0), state

    venv = DummyVecEnv([lambda: gym.make("Pendulum-v1", max_episode_steps=40)] * 2)
    venv.seed(3)
    wrapper = FilterInTheLoop(Damping(), make_filter)
    errors = []

    def compare(local_vars, global_vars):
        i = local_vars["i"]
        if not local_vars["dones"][i]:
            truth = venv.envs[i].unwrapped.state
            error = fx(wrapper.estimates[i], local_vars["actions"][i]) - truth
            error[0] = np.angle(np.exp(1j * error[0]))
            errors.append(np.abs(error).max())

    rewards, _ = evaluate_policy(wrapper, venv, n_eval_episodes=4, callback=compare, warn=False)
    assert np.isfinite(rewards)
    # The estimate is one step behind the env after its step; compare only within episodes.
    # The callback runs after env.step: one model step from the estimate must land on the truth.
    # After a few steps from its vague prior (P0 = 4 I) each filter locks on.
    assert len(errors) > 100 and np.median(errors) < 1e-2 and np.max(errors[-20:]) < 1e-2


def test_a_diverging_filter_is_restarted_from_the_measurement_and_counted():
    """A process model that cannot represent a state (non-finite beyond |x| > 2): the filter
    raises FilterDivergence, the wrapper restarts it from that step's measurement."""

    def fragile_fx(X, u):
        out = _fx(X, u)
        return np.where(np.abs(X[..., :1]) > 2.0, np.inf, out)

    def make_filter():
        return SquareRootUKF(fragile_fx, _hx, Q, R, X0, P0)

    policy = LinearFeedback(GAIN)
    wrapper = FilterInTheLoop(policy, make_filter)
    wrapper.predict(np.array([0.1]), episode_start=np.array([True]))
    first = wrapper.filters[0]
    wrapper.predict(np.array([5.0]), episode_start=np.array([False]))  # fine: predict, update
    wrapper.predict(np.array([5.0]), episode_start=np.array([False]))  # sigma points beyond 2
    assert wrapper.stats.restarts == 1 and wrapper.filters[0] is not first
    fresh = make_filter()
    fresh.update(np.array([5.0]))
    np.testing.assert_array_equal(wrapper.estimates[0], fresh.x)
    assert wrapper.stats.updates == 3  # the diverged filter's two and the fresh one's
    assert wrapper.stats.fallbacks == 1  # a restart is a numerical fallback
