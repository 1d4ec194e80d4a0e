"""Bad input gets a clear error naming the argument (or a reported, counted fallback), never
silent garbage and never a crash deep inside numpy."""

import dataclasses
import traceback
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from script_loading import load_script

import tether_env  # noqa: F401
from controllers.filters import (
    ExtendedKalmanFilter,
    FilterDivergence,
    SquareRootUKF,
    UnscentedKalmanFilter,
)
from controllers.pseudospectral import OptimalControlProblem, solve_ocp
from controllers.rhc import PersistentFallbackWarning
from controllers.tether import tether_rhc
from tether_env.envs.f15_fault import F15FaultEnv
from tether_env.envs.f15_fault_vector import F15FaultVectorEnv
from tether_env.envs.flexible_tether import FlexibleTetherRetrievalEnv
from tether_env.envs.rigid_tether import RigidTetherRetrievalEnv, RigidTetherRetrievalVectorEnv
from tether_env.envs.validation import ResetNeeded
from tether_env.physics import rigid_tether

RIGID = "tether_env/RigidTetherRetrieval-v0"
REPO = Path(__file__).resolve().parents[1]
OUR_CODE = [REPO / "controllers", REPO / "tether_env"]
FILTERS = (SquareRootUKF, UnscentedKalmanFilter, ExtendedKalmanFilter)


def _double_integrator(x, u, t):
    """x' = v, v' = u, batched over rows."""
    return np.column_stack([x[:, 1], u[:, 0]])


def _double_integrator_problem(**kwargs):
    return OptimalControlProblem(_double_integrator, 2, 1, 1.0, np.eye(2), 1.0, **kwargs)


def _raised_by_our_code(error: BaseException) -> bool:
    """Whether the innermost frame of the traceback is in the project's packages."""
    frames = traceback.extract_tb(error.__traceback__)
    innermost = Path(frames[-1].filename).resolve()
    return any(innermost.is_relative_to(root) for root in OUR_CODE)


# --- the pseudospectral solver --------------------------------------------------------------------
@pytest.mark.parametrize("t0", [np.nan, np.inf, -np.inf])
def test_non_finite_t0_raises_instead_of_returning_nan_times(t0):
    with pytest.raises(ValueError, match="^t0 must be finite"):
        solve_ocp(_double_integrator_problem(), [1.0, 0.0], t0, degree=8)


@pytest.mark.parametrize(
    "guess,error,match",
    [
        ((np.full((9, 2), np.nan), 0.0), ValueError, "guess x contains NaN"),
        (
            (np.zeros((5, 2)), 0.0),
            ValueError,
            r"guess x must have shape \(9, 2\).*got shape \(5, 2\)",
        ),
        ((np.zeros(2), np.zeros((9, 3))), ValueError, r"guess u must have shape \(9, 1\)"),
        ("warm", TypeError, "guess must be None, an OCPResult or a tuple"),
        ((0.0,), TypeError, "guess must be None, an OCPResult or a tuple .* of length 1"),
        ((np.zeros(2), "0"), TypeError, "guess u must be numeric"),
    ],
)
def test_bad_guess_raises_naming_it(guess, error, match):
    with pytest.raises(error, match=match):
        solve_ocp(_double_integrator_problem(), [1.0, 0.0], degree=8, guess=guess)


def test_guess_from_another_problem_or_with_nan_values_raises():
    other = OptimalControlProblem(
        rigid_tether.dynamics, 4, 1, 1.0, np.eye(4), 1.0,
        x_desired=[0, 0, 1, 0], jacobians=rigid_tether.jacobians,
    )  # fmt: skip
    foreign = solve_ocp(other, [0.0, 0.0, 1.0, 0.0], degree=8)
    with pytest.raises(ValueError, match=r"OCPResult of another problem.*\(4,\) states"):
        solve_ocp(_double_integrator_problem(), [1.0, 0.0], degree=8, guess=foreign)
    spoilt = dataclasses.replace(foreign, x=np.full_like(foreign.x, np.nan))
    with pytest.raises(ValueError, match="warm-start only from a successful result"):
        solve_ocp(other, [0.0, 0.0, 1.0, 0.0], degree=8, guess=spoilt)


def test_dynamics_of_the_wrong_shape_say_what_was_expected_and_what_came():
    def unbatched(x, u, t):  # written for one state vector, called with all nodes
        return np.array([x[1], -x[0] + u[0]])

    problem = OptimalControlProblem(unbatched, 2, 1, 1.0, np.eye(2), 1.0)
    with pytest.raises(ValueError, match=r"dynamics must return .* shape \(9, 2\).*shape \(2, 2\)"):
        solve_ocp(problem, [1.0, 0.0], degree=8)


def test_dynamics_that_are_not_batched_over_the_jacobian_rows_are_reported():
    def fixed_rows(x, u, t):  # right on the 9 nodes, wrong on the perturbed batch
        return np.column_stack([x[:9, 1], u[:9, 0]])

    problem = OptimalControlProblem(fixed_rows, 2, 1, 1.0, np.eye(2), 1.0)
    with pytest.raises(ValueError, match=r"numerical Jacobians.*returned shape \(9, 2\)"):
        solve_ocp(problem, [1.0, 0.0], degree=8)


def test_callable_references_and_jacobians_of_the_wrong_shape_raise_naming_them():
    problem = _double_integrator_problem(x_desired=lambda t: np.zeros((len(t), 3)))
    with pytest.raises(ValueError, match=r"x_desired must return .* \(9, 2\).*shape \(9, 3\)"):
        solve_ocp(problem, [1.0, 0.0], degree=8)

    def jacobians(x, u, t):
        return np.zeros((len(t), 2, 2)), np.zeros((len(t), 1, 2))  # B transposed

    problem = _double_integrator_problem(jacobians=jacobians)
    with pytest.raises(ValueError, match=r"jacobians\[1\] must return .*\(9, 2, 1\).*\(9, 1, 2\)"):
        solve_ocp(problem, [1.0, 0.0], degree=8)

    problem = _double_integrator_problem(jacobians=lambda x, u, t: np.zeros((9, 2, 2)))
    with pytest.raises(TypeError, match="jacobians must return a tuple of 2 arrays"):
        solve_ocp(problem, [1.0, 0.0], degree=8)


def test_complex_dynamics_output_is_rejected():
    problem = OptimalControlProblem(
        lambda x, u, t: _double_integrator(x, u, t) + 0j, 2, 1, 1.0, np.eye(2), 1.0
    )
    with pytest.raises(TypeError, match="dynamics must return a real array.*complex"):
        solve_ocp(problem, [1.0, 0.0], degree=8)


def test_the_callback_check_costs_no_model_evaluation():
    """With analytic derivatives, a solve calls the dynamics once per iteration: the check of
    the first call's output is done on that call, not on an extra probe."""
    calls = []

    def dynamics(x, u, t):
        calls.append(len(t))
        return rigid_tether.dynamics(x, u, t)

    problem = OptimalControlProblem(
        dynamics, 4, 1, 2.0, np.eye(4), 1.0, x_desired=[0, 0, 1, 0], u_desired=[3.0],
        jacobians=rigid_tether.jacobians, lagrangian_hessian=rigid_tether.lagrangian_hessian,
    )  # fmt: skip
    for _ in range(2):
        calls.clear()
        result = solve_ocp(problem, [0.1, 0.0, 1.0, 0.0], degree=10)
        assert result.success and len(calls) == result.iterations


# --- filters --------------------------------------------------------------------------------------
def _linear_filter(cls, fx, **kwargs):
    return cls(fx, lambda X: X[:, :1], 1e-2 * np.eye(2), [[1.0]], np.zeros(2), np.eye(2), **kwargs)


def test_ekf_with_a_nan_jacobian_raises_instead_of_returning_nan():
    nan_f = (lambda x, u: np.full((2, 2), np.nan), lambda x: np.array([[1.0, 0.0]]))
    ekf = _linear_filter(ExtendedKalmanFilter, lambda X, u: X, jacobians=nan_f)
    with pytest.raises(FilterDivergence, match="Jacobian of fx has NaN"):
        ekf.predict()
    nan_h = (lambda x, u: np.eye(2), lambda x: np.array([[np.nan, 0.0]]))
    ekf = _linear_filter(ExtendedKalmanFilter, lambda X, u: X, jacobians=nan_h)
    ekf.predict()
    with pytest.raises(FilterDivergence, match="Jacobian of hx has NaN"):
        ekf.update(np.array([0.1]))
    assert np.isfinite(ekf.x).all() and np.isfinite(ekf.P).all()


@pytest.mark.parametrize("filter_class", FILTERS)
def test_every_filter_detects_the_overflow_of_an_unstable_model_at_the_same_step(filter_class):
    """x <- 3 x: P_k = 9^k P_0 + q (9^k - 1) / 8 overflows double precision at a step known
    in closed form; every filter (the square-root one included) stops there."""
    p0, q = 1.0, 1e-2
    limit = np.finfo(float).max
    overflow = next(k for k in range(1, 1000) if 9.0**k * (p0 + q / 8) > limit / 2)
    f = _linear_filter(filter_class, lambda X, u: 3.0 * X)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # numpy's overflow notice
        with pytest.raises(FilterDivergence, match="overflowed"):
            for _ in range(400):
                f.predict()
    assert abs(f.stats.predicts - overflow) <= 1


def test_ekf_with_an_unbatched_measurement_model_says_so():
    ekf = _linear_filter(ExtendedKalmanFilter, lambda X, u: X)
    ekf.hx = lambda X: X[0, :1]  # one point, not one row per point
    ekf.predict()
    with pytest.raises(ValueError, match=r"hx must map shape \(\d, 2\) to \(\d, 1\).*\(1,\)"):
        ekf.update(np.array([0.1]))


# --- tether environments --------------------------------------------------------------------------
TETHER_ENVS = (RigidTetherRetrievalEnv, FlexibleTetherRetrievalEnv)


@pytest.mark.parametrize("env_class", TETHER_ENVS)
@pytest.mark.parametrize("action", ["0.5", ["0.5"], None, {"a": 1}])
def test_tether_env_rejects_non_numeric_actions(env_class, action):
    env = env_class()
    env.reset(seed=0)
    with pytest.raises(TypeError, match="action must be (a )?numeric"):
        env.step(action)


def test_tether_vector_env_rejects_non_numeric_actions_and_unknown_options():
    vec = RigidTetherRetrievalVectorEnv(num_envs=2)
    vec.reset(seed=0)
    with pytest.raises(TypeError, match="action must be (a )?numeric"):
        vec.step(np.array(["0.5", "0.5"]))
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \['intial_state'\].*"
                                         r"valid options: \['initial_state'\]"):  # fmt: skip
        vec.reset(options={"intial_state": [0.0, 0.0, 0.5, 0.0]})


@pytest.mark.parametrize("env_class", TETHER_ENVS)
def test_misspelt_reset_option_raises_listing_the_valid_ones(env_class):
    env = env_class()
    with pytest.raises(ValueError, match=r"\['intial_state'\].*valid options: \['initial_state'\]"):
        env.reset(options={"intial_state": [0.0, 0.0, 0.5, 0.0]})


@pytest.mark.parametrize("env_class", TETHER_ENVS)
def test_stepping_after_the_end_raises_instead_of_charging_the_penalty_again(env_class):
    env = env_class()
    env.reset(seed=0, options={"initial_state": [1.5, 1.0, 0.5, 0.0]})
    for _ in range(100):
        _, reward, terminated, truncated, info = env.step(np.array([1.0]))
        if terminated:
            break
    assert terminated and info["termination_reason"] == "tumbling"
    assert reward < -env.termination_penalty  # charged once, on the terminating step
    with pytest.raises(ResetNeeded, match="call reset"):
        env.step(np.array([1.0]))
    assert isinstance(ResetNeeded("x"), gym.error.ResetNeeded | RuntimeError)
    env.reset(seed=0)
    env.step(np.array([0.0]))  # a new episode steps again


def test_stepping_after_the_episode_end_raises():
    env = RigidTetherRetrievalEnv(episode_time=0.02)
    env.reset(seed=0)
    terminations = [env.step(np.array([0.0]))[2] for _ in range(2)]
    assert terminations == [False, True]
    with pytest.raises(ResetNeeded):
        env.step(np.array([0.0]))


@pytest.mark.parametrize("env_class", (RigidTetherRetrievalEnv, RigidTetherRetrievalVectorEnv))
def test_scalar_initial_state_std_is_that_std_on_every_component(env_class):
    scalar = env_class(initial_state_std=0.01)
    listed = env_class(initial_state_std=[0.01] * 4)
    np.testing.assert_array_equal(scalar.reset(seed=3)[0], listed.reset(seed=3)[0])
    assert not np.array_equal(scalar.reset(seed=3)[0], env_class().reset(seed=3)[0])


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(initial_state_std=[0.1, 0.1]), r"initial_state_std must be a scalar or .*\(4,\)"),
        (dict(initial_state_std=-0.1), "initial_state_std must be finite and >= 0"),
        (dict(initial_state=[0.0, 1.0]), r"initial_state must have shape \(4,\), got \(2,\)"),
        (dict(control_dt="0.01"), "control_dt must be numeric"),
        (dict(episode_time=-1.0), "episode_time must be a finite number >= 0.01"),
        (dict(substeps=0), "substeps must be a finite number >= 1"),
    ],
)
def test_bad_tether_env_settings_raise_naming_them(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        RigidTetherRetrievalEnv(**kwargs)


# --- F-15 -----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def f15():
    return F15FaultEnv(episode_time=1.0)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(episode_time=-1), "episode_time must be a finite number >= 0.02"),
        (dict(episode_time=0.0), "episode_time"),
        (dict(crash_penalty=np.nan), "crash_penalty"),
        (
            dict(faults=[{"kind": "loss_of_effectiveness", "target": "aileron", "value": -3}]),
            r"loss_of_effectiveness value \(the remaining effectiveness k\) must lie in \[0, 1\]",
        ),
        (dict(faults=[{"kind": "partial_loss", "target": "aileron", "value": 1.5}]), r"\[0, 1\]"),
        (dict(faults=[{"kind": "hard_over", "target": "rudder", "vlaue": 0.1}]), "vlaue"),
        (dict(faults={"kind": "locked", "target": "rudder"}), "faults must be a sequence"),
    ],
)
def test_bad_f15_configuration_raises_naming_it(f15, kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        F15FaultEnv(plant=f15.plant, **kwargs)


def test_hard_over_beyond_the_surface_travel_raises_with_unit_and_limit(f15):
    limit = f15.plant.surface_max[0]  # the stabilator's upper stop, radians
    fault = {"kind": "hard_over", "target": "stabilator_left", "value": 5.0}
    with pytest.raises(ValueError, match="rad") as error:
        F15FaultEnv(plant=f15.plant, faults=[fault])
    message = str(error.value)
    assert f"{limit:.4g}" in message and f"{np.degrees(limit):.1f} deg" in message
    inside = dict(fault, value=0.5 * limit)
    F15FaultEnv(plant=f15.plant, faults=[inside])  # inside the travel: accepted
    with pytest.raises(ValueError, match="outside its travel"):
        f15.reset(options={"faults": [fault]})


def test_f15_actions_and_options_of_the_wrong_kind_raise_clearly(f15):
    f15.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(4,\).*got shape \(5,\)"):
        f15.step(np.zeros(5))
    with pytest.raises(TypeError, match="action must be (a )?numeric"):
        f15.step("0.5")
    with pytest.raises(ValueError, match=r"\['fault'\].*valid options: \['faults'\]"):
        f15.reset(options={"fault": []})


def test_f15_episode_end_and_vector_env_before_reset_raise_reset_needed(f15):
    env = F15FaultEnv(plant=f15.plant, episode_time=0.04)
    env.reset(seed=0)
    assert [env.step(env.action_trim)[2] for _ in range(2)] == [False, True]
    with pytest.raises(ResetNeeded):
        env.step(env.action_trim)
    vec = F15FaultVectorEnv(num_envs=2, episode_time=1.0)
    with pytest.raises(ResetNeeded, match="reset"):
        vec.step(np.zeros((2, 4)))
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(2, 4\).*got shape \(4,\)"):
        vec.step(np.zeros(4))


# --- the receding-horizon policy ------------------------------------------------------------------
def _run_policy(env, policy, steps, seed=0):
    obs, _ = env.reset(seed=seed)
    start = True
    for _ in range(steps):
        action, _ = policy.predict(obs, episode_start=start)
        start = False
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break


def test_policy_behind_observation_normalisation_warns_once_per_episode():
    env = gym.wrappers.NormalizeObservation(gym.make(RIGID, episode_time=0.3))
    # Behind the normalisation the solves fail in runs (measured: 4 and 8 in a row in these two
    # episodes); a warning after 4 consecutive failures fires once in each.
    policy = tether_rhc(env, fallback_warning_after=4)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _run_policy(env, policy, 20)
        _run_policy(env, policy, 20, seed=1)
    ours = [w for w in caught if issubclass(w.category, PersistentFallbackWarning)]
    assert len(ours) == 2 == policy.fallback_warnings == policy.logs[0].fallback_warnings
    assert "not normalised" in str(ours[0].message)
    # What the warning reports is in the logs: a run of failed solves of the warning's length.
    statuses = policy.logs[0].status
    runs = "".join("F" if s != 0 else "." for s in statuses)
    assert "F" * policy.fallback_warning_after in runs and policy.logs[0].fallbacks > 0


def test_policy_on_the_plant_state_does_not_warn():
    env = gym.make(RIGID, episode_time=0.1)
    policy = tether_rhc(env)
    with warnings.catch_warnings():
        warnings.simplefilter("error", PersistentFallbackWarning)
        _run_policy(env, policy, 10)
    assert policy.fallback_warnings == 0 and policy.logs[0].failures == 0


def test_policy_rejects_an_observation_that_is_not_the_state():
    policy = tether_rhc(gym.make(RIGID))
    with pytest.raises(ValueError, match=r"observation must be the plant state of shape \(4,\)"):
        policy.predict(np.zeros(3))
    with pytest.raises(ValueError, match="fallback_warning_after"):
        tether_rhc(gym.make(RIGID), fallback_warning_after=0)


# --- scripts --------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "script,argv,option",
    [
        ("train.py", ["--algo", "ppo", "--env", RIGID, "--timesteps", "-5"], "--timesteps"),
        ("f15_control.py", ["--episode-time", "-1"], "--episode-time"),
        ("estimation.py", ["--seeds", "0"], "--seeds"),
    ],
)
def test_scripts_reject_non_positive_counts_as_usage_errors(script, argv, option, capsys):
    with pytest.raises(SystemExit) as exit_info:
        load_script(script).main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {option}: must be > 0" in err


# --- random bad arguments -------------------------------------------------------------------------
BAD = st.one_of(
    st.none(),
    st.booleans(),
    st.text(max_size=3),
    st.just("0.5"),
    # Huge integral floats would be valid sizes or step counts, only expensive: left out.
    st.floats(allow_nan=True, allow_infinity=True).filter(
        lambda v: not (np.isfinite(v) and abs(v) >= 1e4 and v == int(v))
    ),
    st.integers(-3, 3),
    st.lists(st.floats(allow_nan=True), max_size=3),
    st.just(np.full((2, 2), np.nan)),
    st.just(np.zeros((3, 1, 2))),
    st.dictionaries(st.text(max_size=2), st.integers(), max_size=2),
    st.just(object()),
)
FAST = settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


def _call_with(make, name, value, names, accepted=(ValueError, TypeError)):
    """Call ``make(name, value)``; it may succeed or raise one of ``accepted`` from our own
    code, with a message that names an argument: ``name`` itself, or one of ``names`` that no
    longer fits it (a valid x0 of another size makes P0 the wrong shape)."""
    try:
        make(name, value)
    except accepted as error:
        assert _raised_by_our_code(error), "".join(traceback.format_exception(error))
        assert any(n in str(error) for n in [name, *names]), f"no argument named in {error}"


PROBLEM_ARGS = dict(dynamics=_double_integrator, n_states=2, n_controls=1, horizon=1.0,
                    Q=np.eye(2), R=1.0)  # fmt: skip


@FAST
@given(
    name=st.sampled_from(list(PROBLEM_ARGS) + ["cross_weight", "terminal_weight", "terminal_map",
                                               "terminal_target", "x_desired", "u_desired",
                                               "jacobians", "lagrangian_hessian"]),
    value=BAD,
)  # fmt: skip
def test_random_bad_problem_arguments(name, value):
    _call_with(
        lambda n, v: OptimalControlProblem(**(PROBLEM_ARGS | {n: v})), name, value, PROBLEM_ARGS
    )


SOLVER_ARGS = dict(x0=[1.0, 0.0], t0=0.0, degree=6, alpha=0.0, beta=0.0, method="newton",
                   guess=None, tol=1e-7, max_iter=20, terminal_costate="exact",
                   max_tail_ratio=0.25)  # fmt: skip


@FAST
@given(name=st.sampled_from(list(SOLVER_ARGS)), value=BAD)
def test_random_bad_solver_arguments(name, value):
    problem = _double_integrator_problem()
    _call_with(lambda n, v: solve_ocp(problem, **(SOLVER_ARGS | {n: v})), name, value, ())


FILTER_ARGS = dict(fx=lambda X, u: X, hx=lambda X: X[:, :1], Q=1e-2 * np.eye(2), R=[[1.0]],
                   x0=np.zeros(2), P0=np.eye(2))  # fmt: skip


@FAST
@given(
    filter_class=st.sampled_from(FILTERS),
    name=st.sampled_from(list(FILTER_ARGS) + ["missing", "residual_z", "forgetting"]),
    value=BAD,
)
def test_random_bad_filter_arguments(filter_class, name, value):
    def make(n, v):
        f = filter_class(**(FILTER_ARGS | {n: v}))
        f.predict()
        f.update(np.array([0.1]))

    accepted = (ValueError, TypeError, FilterDivergence)
    _call_with(make, name, value, FILTER_ARGS, accepted=accepted)


TETHER_ARGS = ["control_dt", "episode_time", "u_max", "R", "u_desired", "min_length",
               "max_length", "max_libration", "termination_penalty", "initial_state",
               "initial_state_std", "substeps", "Q", "S_f", "x_target"]  # fmt: skip


@FAST
@given(
    env_class=st.sampled_from((RigidTetherRetrievalEnv, RigidTetherRetrievalVectorEnv)),
    name=st.sampled_from(TETHER_ARGS),
    value=BAD,
)
def test_random_bad_tether_env_arguments(env_class, name, value):
    def make(n, v):
        env = env_class(**{n: v})
        env.reset(seed=0)
        env.step(np.zeros(env.action_space.shape))

    _call_with(make, name, value, TETHER_ARGS)


@FAST
@given(action=BAD)
def test_random_bad_actions(f15, action):
    envs = [RigidTetherRetrievalEnv(), RigidTetherRetrievalVectorEnv(num_envs=2), f15]
    for env in envs:
        env.reset(seed=0)
        _call_with(lambda _, v, env=env: env.step(v), "action", action, ())
