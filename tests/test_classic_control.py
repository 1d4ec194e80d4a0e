"""The receding-horizon policy on Gymnasium's MountainCarContinuous-v0 and Pendulum-v1."""

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from controllers.classic_control import (
    MountainCarModel,
    PendulumModel,
    mountain_car_rhc,
    pendulum_rhc,
)
from controllers.evaluation import rollout
from controllers.pseudospectral import OptimalControlProblem


@pytest.mark.parametrize("make_model", [MountainCarModel, PendulumModel])
def test_analytic_derivatives_match_numerical_ones(make_model):
    env_id = "MountainCarContinuous-v0" if make_model is MountainCarModel else "Pendulum-v1"
    model = make_model(gym.make(env_id))
    n = 3
    numerical = OptimalControlProblem(model.dynamics, n, 1, 1.0, Q=np.zeros((n, n)), R=1.0)
    rng = np.random.default_rng(0)
    # Positions on both sides of the mountain car's wall (-1.2), where its drag switches on.
    x = np.column_stack([rng.uniform(-1.3, 0.5, 9), rng.normal(0, 0.05, 9), rng.uniform(0, 1, 9)])
    u, t, lam = rng.normal(0, 0.5, (9, 1)), np.zeros(9), rng.normal(0, 10, (9, n))
    for ours, theirs in zip(model.jacobians(x, u, t), numerical.jacobians(x, u, t), strict=True):
        np.testing.assert_allclose(ours, theirs, rtol=1e-6, atol=1e-9)
    ours = model.lagrangian_hessian(x, u, t, lam)
    # Central differences of the Jacobians: accurate to about 1e-5 of the largest entry.
    scale = max(np.abs(block).max() for block in ours)
    for block, theirs in zip(ours, numerical.lagrangian_hessian(x, u, t, lam), strict=True):
        np.testing.assert_allclose(block, theirs, rtol=1e-4, atol=1e-5 * scale)


def test_the_half_step_shift_leaves_only_the_forces_half_step():
    """The environment's semi-implicit Euler step (v += p u - c cos 3x, then x += v) against
    the continuous model integrated by SciPy over one step from state_from_obs: with the
    velocity moved half a step by the slope, the one-step position error is the force's own
    half step p u / 2 (the next force is not known when the state is formed); from the raw
    observation it is larger."""
    env = gym.make("MountainCarContinuous-v0")
    model = MountainCarModel(env)
    observation, _ = env.reset(seed=3)
    shifted, raw, force_half_steps = [], [], []
    for _ in range(60):
        action = np.array([0.5 * np.sign(observation[1] + 1e-9)], dtype=np.float32)
        following, *_ = env.step(action)
        force = action[None, :].astype(float)

        def rate(t, y, force=force):
            return model.dynamics(y[None, :], force, t)[0]

        for errors, state in (
            (shifted, model.state_from_obs(observation)),
            (raw, np.r_[observation.astype(float), 0.0]),
        ):
            flow = solve_ivp(rate, (0.0, 1.0), state, rtol=1e-10, atol=1e-12)
            errors.append(abs(flow.y[0, -1] - following[0]))
        force_half_steps.append(0.5 * model.power * abs(float(action[0])))
        observation = following
    # What remains is of third order in the step: below 15 % of the force's half step.
    np.testing.assert_allclose(shifted, force_half_steps, rtol=0.15)
    assert max(raw) > 3 * max(shifted)


@pytest.fixture(scope="module")
def mountain_car_episodes():
    env = gym.make("MountainCarContinuous-v0")
    policy = mountain_car_rhc(env)
    return [rollout(env, policy, seed=seed) for seed in (0, 2)], policy


def test_mountain_car_reaches_the_goal_with_less_energy_than_the_zoo(mountain_car_episodes):
    episodes, policy = mountain_car_episodes
    for episode in episodes:
        assert episode.terminated and episode.observations[-1][0] >= 0.45
        # It pumps: the first swing goes left of the start before the goal is reached.
        positions = np.array(episode.observations)[:, 0]
        assert positions.min() < positions[0] - 0.2
        actions = np.array(episode.actions)
        assert np.all(np.abs(actions) <= 1.0)
        # Measured 97.4 to 98.9 over seeds 0-99 (98.3 and 98.4 here); rl-baselines3-zoo's
        # best trained agents score 93.5 (TD3, DDPG) and 96.7 (ARS).
        assert episode.episode_return > 97.0
        assert episode.episode_return == pytest.approx(100.0 - 0.1 * np.sum(actions**2), abs=1e-4)
    (log,) = policy.logs
    assert policy.clipped_actions == 0  # the plan is bounded: nothing left to clip
    # Measured 99.6 % over seeds 0-99, every decision of these two.
    assert 1.0 - log.failures / len(log.status) >= 0.99


def test_pendulum_holds_upright_within_the_torque_bound():
    env = gym.make("Pendulum-v1")
    policy = pendulum_rhc(env)
    episode = rollout(env, policy, seed=1)  # starts 0.07 rad from upright
    actions = np.array(episode.actions)
    assert np.all(np.abs(actions) <= 2.0) and np.abs(actions).max() > 1.9  # the bound is reached
    assert np.all(np.array(episode.observations[-100:])[:, 0] > np.cos(0.01))
    assert episode.episode_return > -1.0  # measured -0.39
    (log,) = policy.logs
    assert log.failures == 0 and policy.clipped_actions == 0


def test_the_script_writes_our_score_beside_the_zoos(tmp_path, capsys):
    from script_loading import load_script

    script = load_script("classic_control.py")
    page = tmp_path / "classic_control.md"
    argv = ["--env", "Pendulum-v1", "--episodes", "1", "--seed-start", "1", "--no-progress"]
    script.main([*argv, "--page", str(page), "--plot", str(tmp_path / "phase.png")])
    printed = capsys.readouterr().out
    text = page.read_text()
    assert "- command: `python" in text and "--page" in text
    assert printed.strip() in text
    for algo, (mean, _) in script.ZOO_SCORES["Pendulum-v1"].items():
        assert f"| {algo} (rl-zoo) | {mean:.3f} |" in text
    ours = next(line for line in text.splitlines() if line.startswith("| rhc (ours) |"))
    assert float(ours.split("|")[2]) > -1.0  # seed 1 starts near upright: measured -0.39
    assert (tmp_path / "phase_pendulum.png").exists() and "phase_pendulum.png" in text


def test_pendulum_swings_up_from_low_starts_within_the_torque_bound():
    env = gym.make("Pendulum-v1")
    policy = pendulum_rhc(env)
    for seed in (0, 2):  # starts 0.86 and -1.5 rad from upright, the torque too weak to lift
        episode = rollout(env, policy, seed=seed)
        actions = np.array(episode.actions)
        assert np.all(np.abs(actions) <= 2.0) and np.abs(actions).max() > 1.9  # bound active
        assert np.all(np.array(episode.observations[-50:])[:, 0] > np.cos(0.01))  # upright
        # Measured -125.1 and -117.9; the zoo's agents average -152 to -213 over all starts.
        assert episode.episode_return > -135.0
    assert policy.clipped_actions == 0 and policy.diagnostics().solver_failures == 0
