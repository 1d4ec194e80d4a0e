"""The receding-horizon policy with the square-root filter in the loop on measured tethers."""

import gymnasium as gym
import numpy as np

import tether_env  # noqa: F401
from controllers.evaluation import rollout
from controllers.filters import ExtendedKalmanFilter
from controllers.in_the_loop import FilterInTheLoop
from controllers.tether import tether_filter_factory, tether_rhc

RIGID = "tether_env/RigidTetherRetrieval-v0"


def test_filter_in_the_loop_tracks_the_state_and_matches_full_state_control():
    kwargs = dict(episode_time=1.0, initial_state_std=[0.02, 0.01, 0.01, 0.005])
    measured = gym.make(RIGID, observation="measurement", **kwargs)
    policy = FilterInTheLoop(tether_rhc(measured), tether_filter_factory(measured))
    estimates, truth = [], []
    obs, info = measured.reset(seed=7)
    start = True
    while True:
        action, _ = policy.predict(obs, episode_start=start)
        start = False
        estimates.append(policy.estimates[0].copy())
        truth.append(info["state"])
        obs, _, terminated, truncated, info = measured.step(action)
        if terminated or truncated:
            break
    error = np.abs(np.array(estimates) - np.array(truth))
    # Sensor noise is 1 m in range (5e-5 L) and 1 mrad in angle; rates come from the model.
    assert error[20:, 0].max() < 2e-3 and error[20:, 2].max() < 2e-4
    assert policy.stats.fallbacks == 0

    full = gym.make(RIGID, **kwargs)
    reference = rollout(full, tether_rhc(full), seed=7)
    with_filter = rollout(
        measured,
        FilterInTheLoop(tether_rhc(measured), tether_filter_factory(measured)),
        seed=7,
    )
    # Same initial state (same seed), same objective: the estimate costs little.
    assert abs(with_filter.episode_return - reference.episode_return) < 0.02 * abs(
        reference.episode_return
    )


def test_the_factory_builds_any_filter_class():
    env = gym.make(RIGID, observation="measurement")
    f = tether_filter_factory(env, ExtendedKalmanFilter)()
    f.predict(np.zeros(1))
    f.update(np.array([1.0, 0.0, 1.0, 0.0]))
    assert f.x.shape == (4,) and np.all(np.isfinite(f.P))
