"""Tether retrieval environments: Gymnasium conformance, seeding, the reward as -J, limits."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy.integrate import simpson, solve_ivp

import tether_env  # noqa: F401  (registers the ids)
from tether_env.envs.flexible_tether import FlexibleTetherRetrievalEnv
from tether_env.envs.rigid_tether import RigidTetherRetrievalEnv
from tether_env.physics import rigid_tether as rigid
from tether_env.physics.flexible_tether import FlexibleTether, rigid_equivalent

RIGID = "tether_env/RigidTetherRetrieval-v0"
FLEXIBLE = "tether_env/FlexibleTetherRetrieval-v0"


def _feedback_action(env, state):
    return env.tension_to_action(np.array([rigid.retrieval_feedback(*state)]))


def _run(env, seed=None, options=None, policy=None, max_steps=None):
    """Roll out an episode; returns (observations, rewards, infos)."""
    obs, info = env.reset(seed=seed, options=options)
    observations, rewards, infos = [obs], [], [info]
    while max_steps is None or len(rewards) < max_steps:
        action = policy(env.unwrapped, info["state"])
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        rewards.append(reward)
        infos.append(info)
        if terminated or truncated:
            break
    return np.array(observations), np.array(rewards), infos


@pytest.mark.parametrize("env_id", [RIGID, FLEXIBLE])
@pytest.mark.parametrize("observation", ["state", "measurement"])
def test_check_env_passes_without_warnings(env_id, observation):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(env_id, observation=observation)
        check_env(env.unwrapped)
        env.close()


def test_action_map_and_objective_contract():
    env = gym.make(RIGID).unwrapped
    assert env.u_max >= 6.0
    np.testing.assert_allclose(env.action_to_tension([-1.0, 1.0]), [0.0, env.u_max])
    u = np.array([0.15, 3.0, 5.85])
    np.testing.assert_allclose(env.action_to_tension(env.tension_to_action(u)), u)
    assert env.control_dt == 0.01 and env.episode_time == pytest.approx(4 * math.pi)
    np.testing.assert_array_equal(env.x_target, [0, 0, 0.05, 0])
    np.testing.assert_array_equal(env.Q, np.eye(4))
    np.testing.assert_array_equal(env.S_f, np.diag([1.0, 1.0, 10.0, 1.0]))
    assert env.R == 1.0 and env.u_desired == 0.15


@pytest.mark.parametrize("env_id", [RIGID, FLEXIBLE])
def test_nonfinite_actions_raise_and_out_of_range_is_clipped_and_flagged(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    for bad in (np.nan, np.inf, -np.inf):
        with pytest.raises(ValueError):
            env.step(np.array([bad]))
    _, _, _, _, info = env.step(np.array([-3.0], dtype=np.float32))
    assert info["action_clipped"] and info["negative_tension_requested"]
    assert info["tension"] == 0.0 and info["slack"]
    _, _, _, _, info = env.step(np.array([2.0]))
    assert info["action_clipped"] and not info["negative_tension_requested"]
    assert info["tension"] == env.unwrapped.u_max
    assert info["tension_N"] == pytest.approx(env.unwrapped.u_max * 12.80, rel=1e-3)
    _, _, _, _, info = env.step(np.array([0.0]))
    assert not info["action_clipped"]


def test_same_seed_same_episode_and_streams_are_independent():
    kwargs = {"observation": "measurement", "initial_state_std": [0.05, 0.01, 0.0, 0.0]}
    first = _run(gym.make(RIGID, **kwargs), seed=7, policy=_feedback_action, max_steps=200)
    second = _run(gym.make(RIGID, **kwargs), seed=7, policy=_feedback_action, max_steps=200)
    other = _run(gym.make(RIGID, **kwargs), seed=8, policy=_feedback_action, max_steps=200)
    np.testing.assert_array_equal(first[0], second[0])
    np.testing.assert_array_equal(first[1], second[1])
    assert not np.array_equal(first[0], other[0])
    # switching the initial-state perturbation off changes no sensor's noise draw
    quiet = _run(
        gym.make(RIGID, observation="measurement"), seed=7, policy=_feedback_action, max_steps=1
    )
    noise_first = first[0][0] - first[2][0]["state"][[2, 0, 2, 3]]
    noise_quiet = quiet[0][0] - quiet[2][0]["state"][[2, 0, 2, 3]]
    np.testing.assert_allclose(noise_first, noise_quiet, rtol=0, atol=1e-15)
    assert np.all(np.abs(noise_quiet) > 0)


def test_flexible_same_seed_same_episode():
    runs = [
        _run(
            gym.make(FLEXIBLE, observation="measurement"),
            seed=3,
            policy=_feedback_action,
            max_steps=30,
        )
        for _ in range(2)
    ]
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


def test_measurement_noise_levels_are_as_documented():
    env = gym.make(RIGID, observation="measurement").unwrapped
    env.reset(seed=1)
    noise = np.array(
        [env.step(np.array([env.tension_to_action(3.0)]))[0] - [1, 0, 1, 0] for _ in range(1000)]
    )
    length = env.parameters.length
    expected = [1.0 / length, 1e-3, 0.5 / length, 1e-3 / (length * env.parameters.orbit_rate)]
    np.testing.assert_allclose(noise.std(axis=0), expected, rtol=0.1)


def _rigid_cost_reference(x0, tensions, dts, env):
    """J by an independent integration (DOP853) of the state augmented by the running cost."""

    def rhs(t, z, u):
        x = z[:4]
        xdot = rigid.dynamics(x[None, :], np.array([[u]]))[0]
        d = x - env.x_target
        return np.append(xdot, 0.5 * (d @ env.Q @ d + env.R * (u - env.u_desired) ** 2))

    z = np.append(x0, 0.0)
    for u, dt in zip(tensions, dts, strict=True):
        z = solve_ivp(rhs, (0, dt), z, args=(u,), method="DOP853", rtol=1e-12, atol=1e-13).y[:, -1]
    return z[4] + float(env.terminal_cost(z[:4])), z[:4]


def test_rigid_return_is_minus_j():
    # an episode length that is not a multiple of the sample: the last step is shortened
    env = gym.make(RIGID, episode_time=1.005)
    _, rewards, infos = _run(env, seed=0, policy=_feedback_action)
    assert len(rewards) == 101 and infos[-1]["time"] == pytest.approx(1.005, abs=1e-14)
    tensions = [info["tension"] for info in infos[1:]]
    dts = np.diff([info["time"] for info in infos])
    j, x_end = _rigid_cost_reference(infos[0]["state"], tensions, dts, env.unwrapped)
    np.testing.assert_allclose(infos[-1]["state"], x_end, atol=1e-9)
    assert -rewards.sum() == pytest.approx(j, rel=1e-9)


def test_rigid_paper_retrieval_completes_under_the_baseline_feedback():
    _, rewards, infos = _run(gym.make(RIGID), seed=0, policy=_feedback_action)
    assert len(rewards) == 1257 and infos[-1]["termination_reason"] == "episode_end"
    assert infos[-1]["state"][2] < 0.06
    assert max(abs(info["state"][0]) for info in infos) < math.radians(20)
    assert 0 < -rewards.sum() < 20


def test_flexible_return_is_minus_j_of_the_true_trajectory():
    """Sum of rewards vs J recomputed on a 10x finer RK4 run with Simpson quadrature."""
    env = gym.make(FLEXIBLE, episode_time=1.0)
    _, rewards, infos = _run(env, seed=0, policy=_feedback_action)
    unwrapped = env.unwrapped
    fine = FlexibleTether(integrator="rk4", step_factor=0.15)
    fine.reset_equilibrium(1.0)
    total = 0.0
    for info in infos[1:]:
        tips = [(fine.positions[-1].copy(), fine.velocities[-1].copy())]
        for _ in range(10):
            fine.advance(info["tension"], 0.001)
            tips.append((fine.positions[-1].copy(), fine.velocities[-1].copy()))
        p, v = (np.array(a) for a in zip(*tips, strict=True))
        density = unwrapped.state_cost(*rigid_equivalent(p, v))
        total += simpson(density, dx=0.001) + unwrapped.control_cost_rate(info["tension"]) * 0.01
    total += float(unwrapped.terminal_cost(fine.rigid_state()))
    assert -rewards.sum() == pytest.approx(total, rel=1e-5)
    np.testing.assert_allclose(infos[-1]["state"], fine.rigid_state(), atol=1e-5)


def test_flexible_start_is_the_static_equilibrium_and_beads_are_reeled_in():
    env = gym.make(FLEXIBLE)
    obs, info = env.reset(seed=0)
    assert obs[2] == pytest.approx(1.00065, abs=1e-5) and info["n_beads"] == 5
    assert info["hold_tension"] == pytest.approx(3.0530, abs=1e-4)
    _, _, infos = _run(env, seed=0, policy=_feedback_action, max_steps=700)
    assert infos[-1]["n_beads"] < 5
    assert sum(i["beads_reeled"] for i in infos[1:]) == 5 - infos[-1]["n_beads"]
    assert infos[-1]["reeled_mass"] == pytest.approx(
        (5 - infos[-1]["n_beads"]) * env.unwrapped.tether.density * 0.2
    )


@pytest.mark.parametrize("env_cls", [RigidTetherRetrievalEnv, FlexibleTetherRetrievalEnv])
def test_termination_reasons(env_cls):
    env = env_cls()
    full = np.array([1.0])
    _, _, infos = _run(
        env,
        options={"initial_state": [1.5, 1.0, 0.5, 0.0]},
        policy=lambda e, x: full,
        max_steps=100,
    )
    assert infos[-1]["termination_reason"] == "tumbling"
    _, rewards, infos = _run(
        env,
        options={"initial_state": [0.0, 0.0, 0.02, -0.05]},
        policy=lambda e, x: full,
        max_steps=100,
    )
    assert infos[-1]["termination_reason"] == "reeled_in"
    assert rewards[-1] < -env.termination_penalty
    slack = np.array([-1.0])  # zero tension: gravity gradient pays the tether out
    _, rewards, infos = _run(
        env,
        options={"initial_state": [0.0, 0.0, 1.4, 0.5]},
        policy=lambda e, x: slack,
        max_steps=200,
    )
    assert infos[-1]["termination_reason"] == "overdeployed"
    assert infos[-1]["state"][2] >= env.max_length
    assert rewards[-1] < -env.termination_penalty
    _, rewards, infos = _run(
        env,
        options={"initial_state": [0.0, 1e200, 0.5, 0.0]},
        policy=lambda e, x: full,
        max_steps=100,
    )
    assert infos[-1]["termination_reason"] == "diverged"
    assert rewards[-1] == -env.termination_penalty


def test_vector_env_matches_single_env_and_autoresets():
    count = 3
    kwargs = {"episode_time": 0.5}
    vec = gym.make_vec(RIGID, num_envs=count, vectorization_mode="vector_entry_point", **kwargs)
    starts = np.array([[0.0, 0.0, 1.0, 0.0], [0.2, -0.1, 0.7, 0.05], [-0.3, 0.2, 0.4, 0.0]])
    obs, _ = vec.reset(seed=0, options={"initial_state": starts})
    singles = [gym.make(RIGID, **kwargs) for _ in range(count)]
    single_obs = [
        s.reset(options={"initial_state": x})[0] for s, x in zip(singles, starts, strict=True)
    ]
    np.testing.assert_array_equal(obs, single_obs)
    rng = np.random.default_rng(0)
    for _ in range(50):
        actions = rng.uniform(-1.2, 1.2, (count, 1))
        obs, rewards, terminated, truncated, info = vec.step(actions)
        for k, single in enumerate(singles):
            o, r, te, tr, i = single.step(actions[k])
            np.testing.assert_allclose(obs[k], o, rtol=1e-13, atol=1e-14)
            assert rewards[k] == pytest.approx(r, rel=1e-12)
            assert (terminated[k], truncated[k]) == (te, tr)
            assert info["action_clipped"][k] == i["action_clipped"]
    # The task's end is a termination (every sub-env reaches it on the same step).
    assert np.all(terminated) and not np.any(truncated)
    assert set(info["termination_reason"]) == {"episode_end"}
    obs, rewards, terminated, truncated, _ = vec.step(np.zeros((count, 1)))
    np.testing.assert_array_equal(obs, starts)  # next-step autoreset
    np.testing.assert_array_equal(rewards, 0.0)
    with pytest.raises(ValueError):
        vec.step(np.full((count, 1), np.nan))


@pytest.mark.parametrize("env_id", [RIGID, FLEXIBLE])
def test_rgb_array_render_draws_the_tether(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.array([0.0]))
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    assert frame.std() > 10  # not a blank canvas
    env.close()


def test_reel_and_sensor_faults_through_the_shared_fault_api():
    onset_seconds = 0.05 / gym.make(RIGID).unwrapped.parameters.orbit_rate  # tau = 0.05
    faults = [
        {"kind": "loss_of_effectiveness", "target": "reel", "onset": onset_seconds, "value": 0.5},
        {"kind": "sensor_bias", "target": "range", "onset": onset_seconds, "value": 0.01},
    ]
    env = gym.make(RIGID, observation="measurement", faults=faults)
    clean = gym.make(RIGID, observation="measurement")
    env.reset(seed=4)
    clean.reset(seed=4)
    action = np.array([env.unwrapped.tension_to_action(3.0)])
    for k in range(10):
        obs, _, _, _, info = env.step(action)
        clean_obs, _, _, _, clean_info = clean.step(action)
        assert info["commanded_tension"] == pytest.approx(3.0)
        assert info["tension"] == pytest.approx(3.0 if k < 5 else 1.5)
        if info["time"] < 0.05 - 1e-9:
            np.testing.assert_array_equal(obs, clean_obs)
    assert info["faults"][0]["active"] and info["faults"][1]["active"]
    # the same noise draws, the bias on top; the weaker reel lets the subsatellite climb
    assert obs[0] - clean_obs[0] == pytest.approx(0.01 + info["state"][2] - clean_info["state"][2])
    assert info["state"][2] > clean_info["state"][2]


@pytest.mark.parametrize("env_id", [RIGID, FLEXIBLE])
def test_losing_the_tether_early_costs_the_remaining_time(env_id):
    """The same loss (paying out at zero tension until over-deployed) in an episode twice as
    long: every step's reward is the same but the last, which charges the extra time at the
    failing step's state-cost rate (the cheapest continuation from there), so ending the
    episode early saves nothing over flying on in that state."""
    slack = np.array([-1.0])
    runs = []
    for episode_time in (2.0 * np.pi, 4.0 * np.pi):
        env = gym.make(env_id, episode_time=episode_time).unwrapped
        _, rewards, infos = _run(env, seed=0, policy=lambda e, x: slack, max_steps=500)
        assert infos[-1]["termination_reason"] == "overdeployed"
        runs.append((env, rewards, infos[-1]))
    (short_env, short, info), (_, long, _) = runs
    np.testing.assert_array_equal(short[:-1], long[:-1])
    state_cost = (
        info["step_cost"]
        - short_env.terminal_cost(info["state"])
        - short_env.control_cost_rate(0.0) * short_env.control_dt
    )
    extra = 2.0 * np.pi * state_cost / short_env.control_dt
    assert extra > 5.0  # out at 30 km the state cost is large
    assert short[-1] - long[-1] == pytest.approx(extra, rel=1e-12)
    # And the charge: penalty and the remaining time on top of the objective's share.
    remaining = short_env.episode_time - info["time"]
    rate = state_cost / short_env.control_dt
    expected = info["step_cost"] + short_env.termination_penalty + remaining * rate
    assert -short[-1] == pytest.approx(expected, rel=1e-12)
