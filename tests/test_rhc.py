"""The receding-horizon policy on the tether environments."""

import gymnasium as gym
import numpy as np
import pytest

import tether_env  # noqa: F401
from controllers.evaluation import rollout
from controllers.pseudospectral import solve_ocp
from controllers.tether import retrieval_oracle, retrieval_problem, tether_rhc

RIGID = "tether_env/RigidTetherRetrieval-v0"


def short_env(length=0.3):
    return gym.make(RIGID, episode_time=length)


def test_first_decision_is_the_open_loop_optimum_initial_control():
    env = short_env()
    policy = tether_rhc(env)
    obs, _ = env.reset(seed=0)
    action, _ = policy.predict(obs, episode_start=True)
    optimum = solve_ocp(retrieval_problem(), obs, degree=30, alpha=0.94, beta=0.94)
    assert optimum.success
    expected = env.unwrapped.tension_to_action(optimum.u[0, 0])
    assert action.shape == (1,)
    assert action[0] == pytest.approx(expected, abs=1e-6)  # float32 action


@pytest.mark.slow
def test_closed_loop_cost_is_close_to_the_whole_episode_optimum():
    env = gym.make(RIGID)
    episode = rollout(env, tether_rhc(env), seed=0)
    closed_loop = -episode.episode_return
    task = env.unwrapped
    oracle = retrieval_oracle(
        task,
        episode.infos[0]["state"],
        episode.info_array("time"),
        episode.info_array("state"),
        episode.info_array("tension")[1:],
    )
    assert oracle.success, oracle.message
    # Same objective, so the optimum with continuous control over the whole episode is a lower
    # bound; the gap comes from the 2-rad horizon and the 0.01 zero-order hold.
    assert oracle.cost < closed_loop < 1.01 * oracle.cost
    assert episode.infos[-1]["state"][2] < 0.07
    assert np.all(episode.info_array("tension")[1:] > 0.0)


def test_evaluate_policy_on_a_vectorised_env_equals_our_loop():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy

    starts = [np.array([0.05, 0.0, 1.0, 0.0]), np.array([-0.1, 0.02, 0.95, 0.0])]
    ours = []
    for x0 in starts:
        env = short_env()
        ours.append(rollout(env, tether_rhc(env), options={"initial_state": x0}).episode_return)

    vec = make_vec_env(lambda: short_env(), n_envs=2)
    vec.set_options([{"initial_state": x0} for x0 in starts])
    policy = tether_rhc(short_env())
    returns, lengths = evaluate_policy(policy, vec, n_eval_episodes=2, return_episode_rewards=True)
    assert len(policy.logs) == 2  # one warm start per sub-environment
    # SB3 accumulates the rewards in float32.
    np.testing.assert_allclose(sorted(returns), sorted(ours), rtol=1e-6)


def test_episode_start_restarts_the_warm_start():
    env = short_env()
    policy = tether_rhc(env)
    obs, _ = env.reset(seed=0)
    first, _ = policy.predict(obs, episode_start=True)
    for _ in range(5):
        obs, *_ = env.step(policy.predict(obs)[0])
    again_obs, _ = env.reset(seed=0)
    again, _ = policy.predict(again_obs, episode_start=True)
    assert again == pytest.approx(first, abs=0)
    assert policy.logs[0].iterations[-1] == policy.logs[0].iterations[0]  # a cold solve again


def test_solver_failure_falls_back_and_is_counted():
    env = short_env()
    task = env.unwrapped
    policy = tether_rhc(env)
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        obs, *_ = env.step(policy.predict(obs)[0])
    planned = policy._subenvs[0].plan
    policy.solver_options["max_iter"] = 1  # impossible cap: every solve now fails
    action, _ = policy.predict(obs)
    log = policy.logs[0]
    assert log.status[-1] == 1 and log.applied[-1] == "previous plan"
    expected = task.tension_to_action(planned.interpolate(3 * task.control_dt)[1][0])
    assert action[0] == pytest.approx(expected, abs=1e-6)
    assert log.failures == 1 and log.fallbacks == 1

    cold = tether_rhc(env, max_iter=1)
    action, _ = cold.predict(obs, episode_start=True)
    assert cold.logs[0].applied == ["u_d"] and cold.logs[0].fallbacks == 1
    assert action[0] == pytest.approx(task.tension_to_action(task.u_desired), abs=1e-6)


def test_delay_applies_the_previous_plan_until_the_new_one_is_ready():
    env = short_env()
    dt = env.unwrapped.control_dt
    policy = tether_rhc(env, delay=2.5 * dt)  # ready 3 samples later
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(policy.predict(obs, episode_start=not policy.logs)[0])
    assert policy.logs[0].applied == ["waiting"] * 3 + ["delayed"] * 2
    assert policy.logs[0].fallbacks == 0


def test_bad_observation_raises():
    policy = tether_rhc(short_env())
    with pytest.raises(ValueError, match="NaN"):
        policy.predict(np.array([0.0, np.nan, 1.0, 0.0]))
