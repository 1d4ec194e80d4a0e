"""The receding-horizon policy on the tether environments."""

import gymnasium as gym
import numpy as np
import pytest

import tether_env  # noqa: F401
from controllers.evaluation import rollout
from controllers.pseudospectral import OptimalControlProblem, solve_ocp
from controllers.rhc import RecedingHorizonPolicy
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


# --- Hooks for other environments: state_from_obs, initial_guess, action bounds ---------------

SOLVER = dict(degree=20, alpha=0.0)


def integrator_problem(**kwargs):
    """x' = u, 1/2 int (x^2 + u^2) + 1/2 x(T)^2: the Riccati solution is constant, P = 1, so the
    optimal control is u = -x at every time (closed form)."""
    return OptimalControlProblem(
        lambda x, u, t: u.copy(), 1, 1, 1.0, Q=1.0, R=1.0, terminal_weight=1.0, **kwargs
    )


def pendulum_problem():
    """A nonlinear plant (th' = w, w' = -sin th + u) that Newton needs several iterations for."""

    def dynamics(x, u, t):
        return np.column_stack([x[:, 1], -np.sin(x[:, 0]) + u[:, 0]])

    return OptimalControlProblem(dynamics, 2, 1, 2.0, Q=np.eye(2), R=1.0, terminal_weight=1.0)


def angle_of(observation):
    """The angle observed as (cos, sin)."""
    return np.array([np.arctan2(observation[1], observation[0])])


def test_state_from_obs_maps_the_observation_to_the_model_state():
    theta = 0.4
    observation = np.array([np.cos(theta), np.sin(theta)])
    policy = RecedingHorizonPolicy(
        integrator_problem(), control_dt=0.1, state_from_obs=angle_of, **SOLVER
    )
    action, _ = policy.predict(observation, episode_start=True)
    assert action[0] == pytest.approx(-theta, abs=1e-6)  # u = -x, the closed form
    plain = RecedingHorizonPolicy(integrator_problem(), control_dt=0.1, **SOLVER)
    with pytest.raises(ValueError, match=r"observation must be the plant state of shape \(1,\)"):
        plain.predict(observation, episode_start=True)


def test_actions_are_clipped_to_the_action_space_and_counted():
    from gymnasium.spaces import Box

    space = Box(-2.0, 2.0, (1,), np.float32)
    policy = RecedingHorizonPolicy.for_action_space(
        integrator_problem(), space, control_dt=0.1, **SOLVER
    )
    small, _ = policy.predict(np.array([1.5]), episode_start=True)
    assert small[0] == pytest.approx(-1.5, abs=1e-6)  # inside [-2, 2]: not clipped to [-1, 1]
    large, _ = policy.predict(np.array([3.0]), episode_start=True)
    assert large[0] == -2.0
    assert policy.logs[0].clipped_actions == 1 and policy.clipped_actions == 1
    # With the action space as control bounds the plan respects it: nothing left to clip.
    bounded = RecedingHorizonPolicy.for_action_space(
        integrator_problem(control_bounds=(-2.0, 2.0)), space, control_dt=0.1, **SOLVER
    )
    action, _ = bounded.predict(np.array([3.0]), episode_start=True)
    assert action[0] == -2.0 and bounded.clipped_actions == 0
    with pytest.raises(TypeError, match="action_space must be a Box"):
        RecedingHorizonPolicy.for_action_space(integrator_problem(), object(), control_dt=0.1)


def test_initial_guess_starts_the_first_solve_of_every_episode():
    problem, x0 = pendulum_problem(), np.array([1.0, 0.0])
    optimum = solve_ocp(problem, x0, **SOLVER)
    assert optimum.success and optimum.iterations > 2
    # One iteration is enough only from the optimum itself.
    exact = RecedingHorizonPolicy(
        problem, control_dt=0.1, max_iter=1, initial_guess=(optimum.x, optimum.u, optimum.lam),
        **SOLVER,
    )  # fmt: skip
    action, _ = exact.predict(x0, episode_start=True)
    assert exact.logs[0].status == [0] and exact.logs[0].applied == ["solved"]
    assert action[0] == pytest.approx(optimum.u[0, 0], abs=1e-6)
    default = RecedingHorizonPolicy(problem, control_dt=0.1, max_iter=1, **SOLVER)
    default.predict(x0, episode_start=True)
    assert default.logs[0].status == [1] and default.logs[0].applied == ["u_d"]

    calls = []

    def from_the_optimum(state, time):
        calls.append((state.copy(), time))
        plan = solve_ocp(problem, state, time, **SOLVER)
        return plan.x, plan.u, plan.lam

    policy = RecedingHorizonPolicy(
        problem, control_dt=0.1, max_iter=1, initial_guess=from_the_optimum, **SOLVER
    )
    observation = x0
    for step in range(3):
        action, _ = policy.predict(observation, episode_start=step == 0)
        observation = policy._subenvs[0].plan.interpolate(0.1 * (step + 1))[0] + 1e-3
    log = policy.logs[0]
    # The warm starts (a shifted plan from a perturbed state) fail in one iteration and are
    # solved again from initial_guess: every decision is a converged plan.
    assert log.failures == 0 and log.retries == 2 and log.applied == ["solved"] * 3
    assert len(calls) == 3 and calls[0][1] == 0.0 and calls[1][1] == pytest.approx(0.1)
    np.testing.assert_array_equal(calls[0][0], x0)


@pytest.mark.parametrize(
    ("options", "error", "match"),
    [
        (dict(state_from_obs="angle"), TypeError, "state_from_obs must be None or a callable"),
        (dict(initial_guess=3.0), TypeError, "initial_guess must be None, a tuple"),
        (dict(initial_guess=(0.0,)), ValueError, "initial_guess must be a tuple .* length 1"),
        (dict(initial_guess=(0.0, np.nan)), ValueError, "initial_guess u contains NaN"),
        (dict(initial_guess=("x", 0.0)), TypeError, "initial_guess x must be numeric"),
        (dict(to_action=1.0), TypeError, "to_action must be callable"),
        (dict(action_low=1.0, action_high=-1.0), ValueError, "action_low and action_high"),
    ],
)
def test_invalid_hooks_raise_naming_the_argument(options, error, match):
    with pytest.raises(error, match=match):
        RecedingHorizonPolicy(integrator_problem(), control_dt=0.1, **options)


def test_invalid_hook_outputs_raise_at_predict_naming_the_hook():
    policy = RecedingHorizonPolicy(
        integrator_problem(), control_dt=0.1, initial_guess=lambda s, t: (np.zeros(5), 0.0)
    )
    with pytest.raises(
        ValueError, match=r"guess x \(from initial_guess\) must have shape \(31, 1\)"
    ):
        policy.predict(np.array([1.0]), episode_start=True)
    returns_list = RecedingHorizonPolicy(
        integrator_problem(), control_dt=0.1, initial_guess=lambda s, t: np.zeros(3)
    )
    with pytest.raises(TypeError, match="initial_guess must return a tuple"):
        returns_list.predict(np.array([1.0]), episode_start=True)
    nan_state = RecedingHorizonPolicy(
        integrator_problem(), control_dt=0.1, state_from_obs=lambda o: np.array([np.nan])
    )
    with pytest.raises(ValueError, match="state_from_obs.*finite state"):
        nan_state.predict(np.array([1.0]), episode_start=True)
