"""Receding-horizon control with the pseudospectral solver, as an SB3-style policy.

At every sample the policy solves the optimal control problem of its prior model over
[t, t + T] from the observed state, warm-started from its previous solution (which
:func:`~controllers.pseudospectral.solve_ocp` interpolates at the new nodes: the previous plan
shifted by one sample), and applies the converged control at the current time (Williams, step 5).
"""

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from controllers.evaluation import Diagnostics
from controllers.pseudospectral import OCPResult, OptimalControlProblem, solve_ocp
from controllers.pseudospectral.inputs import guess_part
from controllers.pseudospectral.problem import float_array

__all__ = ["DecisionLog", "PersistentFallbackWarning", "RecedingHorizonPolicy"]

DEFAULT_FALLBACK_WARNING_AFTER = 5
"""Consecutive failed solves after which :class:`RecedingHorizonPolicy` warns (once per
episode): a run that long means the controller is no longer controlling."""


class PersistentFallbackWarning(RuntimeWarning):
    """A receding-horizon policy's solves keep failing: it is applying fallbacks, not plans."""


@dataclass
class DecisionLog:
    """Per-decision record of one sub-environment: wall latency [s], iterations, solver
    status, and what was applied: "solved" (this decision's plan), "delayed" (an earlier plan,
    while this one is still being computed), "waiting" (u_d, before the first plan is ready),
    "previous plan" or "u_d" (fallbacks after a failed solve: the last successful plan at the
    current time, else the desired control)."""

    latency: list = field(default_factory=list)
    iterations: list = field(default_factory=list)
    status: list = field(default_factory=list)
    applied: list = field(default_factory=list)
    fallback_warnings: int = 0
    """Episodes in which a :class:`PersistentFallbackWarning` was issued."""
    retries: int = 0
    """Decisions whose warm-started solve failed and that were solved again from
    ``initial_guess`` (their latency and iterations include both solves; their status is the
    second's)."""
    clipped_actions: int = 0
    """Decisions whose action (``to_action`` of the control) lay outside [action_low,
    action_high] in some component and was clipped to it."""

    @property
    def failures(self) -> int:
        return sum(1 for s in self.status if s != 0)

    @property
    def fallbacks(self) -> int:
        """Decisions whose solve failed, so that the previous plan or u_d was applied."""
        return sum(1 for a in self.applied if a in ("previous plan", "u_d"))


def _unchanged(control):
    """The default ``to_action``: the control is the action."""
    return control


def _check_initial_guess(initial_guess, returned: bool = False) -> None:
    """TypeError / ValueError naming ``initial_guess`` unless it is None, a callable or a
    tuple (x, u[, lam]) of finite numbers (their shapes are checked against the problem's at
    the first solve); ``returned``: the value a callable initial_guess returned, a tuple."""
    if not returned and (initial_guess is None or callable(initial_guess)):
        return
    if not isinstance(initial_guess, tuple | list):
        expected = (
            "a tuple (x, u[, lam])"
            if returned
            else "None, a tuple (x, u[, lam]) or a callable initial_guess(state, time)"
        )
        raise TypeError(
            f"initial_guess must {'return' if returned else 'be'} {expected}, got "
            f"{type(initial_guess).__name__}"
        )
    if not 2 <= len(initial_guess) <= 3:
        raise ValueError(
            f"initial_guess must be a tuple (x, u[, lam]), got length {len(initial_guess)}"
        )
    for name, part in zip(("x", "u", "lam"), initial_guess, strict=False):
        if not np.all(np.isfinite(float_array(f"initial_guess {name}", part))):
            raise ValueError(f"initial_guess {name} contains NaN or inf")


class _SubEnvState:
    """Warm start, clock and pending (delayed) decisions of one sub-environment."""

    def __init__(self):
        self.time = 0.0
        self.plan: OCPResult | None = None  # last successful solution
        self.pending: list = []  # (time it becomes available, plan or None)
        self.consecutive_failures = 0
        self.warned = False  # a PersistentFallbackWarning was issued in this episode


class RecedingHorizonPolicy:
    """Pseudospectral receding-horizon controller with SB3's ``predict`` interface.

    Parameters
    ----------
    problem : OptimalControlProblem or callable
        The prior model and objective over one horizon, or a factory ``problem(state, time) ->
        OptimalControlProblem`` called at every decision with the plant state (the output of
        ``state_from_obs``) and the policy's clock (for models whose parameters change, e.g.
        from an estimator, or horizons that shrink towards a fixed final time).
    control_dt : float
        Sample period (the problem's time unit); the policy's clock advances by it per call.
    to_action : callable, optional
        Maps the solver's control (array (m,)) to the environment's action (for the tether
        environments, their ``tension_to_action``). Default: the control is the action.
    action_low, action_high : float or array
        Bounds of the environment's action space (default [-1, 1]); see "Actions".
        :meth:`for_action_space` takes them from a Box action space instead.
    state_from_obs : callable, optional
        ``state_from_obs(observation) -> state (n,)``: the plant state, in the units of the
        problem's dynamics, that an observation describes (e.g. an angle observed as its
        cosine and sine). Default: the observation is the state.
    initial_guess : None, tuple or callable
        The guess of every solve without a warm start (the first decision of an episode, and
        decisions after failures left no plan covering the current time): None takes the
        problem's x_desired and u_desired; a tuple (x, u[, lam]) of nodal values or constants
        broadcast to them, as :func:`solve_ocp`'s ``guess``; a callable ``initial_guess(state,
        time)`` returning such a tuple (e.g. a heuristic trajectory simulated from the state).
        When it is given, a warm-started solve that fails is solved again from it before the
        decision falls back (:attr:`DecisionLog.retries`): the previous plan is a poor guess
        when the plant did what the model cannot (hit a wall, was pushed).
    degree, alpha, beta, method, tol, max_iter, max_tail_ratio
        Solver settings (see :func:`solve_ocp`); ``beta`` defaults to ``alpha``. The defaults,
        N = 30, alpha = beta = 0.94, Newton, are the paper's retrieval settings with our method.
    delay : float or "measured"
        Computation delay: each decision is applied only ``delay`` time units after the
        observation it used (rounded up to whole samples), or after its measured wall latency
        times ``time_unit_seconds``; in between the previous plan keeps being applied. The
        paper ignores it (0).
    time_unit_seconds : float
        Seconds of wall time per unit of problem time (needed by ``delay="measured"``).
    fallback_warning_after : int
        Warn (:class:`PersistentFallbackWarning`) when this many consecutive solves of one
        sub-environment have failed, at most once per episode (default
        :data:`DEFAULT_FALLBACK_WARNING_AFTER`, 5).

    Observations
    ------------
    Every row of the observation is mapped by ``state_from_obs`` (identity by default) to
    the plant state in the units of the problem's dynamics: the initial condition x0 of the
    solve. The raw observation must be finite, and so must the state, of shape (n,). Do not
    put an observation normalisation (e.g. ``gymnasium.wrappers.NormalizeObservation``) or
    any other transformation that ``state_from_obs`` does not undo between the environment
    and this policy: the solves then start from a state the model does not describe, fail or
    steer the wrong plant, and the policy falls back.

    Actions
    -------
    The action is ``to_action(u)`` of the plan's control u at the current time, clipped
    componentwise to [action_low, action_high] and returned as float32. A plan whose control
    maps outside that box is therefore applied clipped, not as planned, and the decision is
    counted in :attr:`DecisionLog.clipped_actions` (:attr:`clipped_actions` sums them). Give
    the problem ``control_bounds`` equal to the action space (mapped back through
    ``to_action``) so that the plan itself respects the actuator: the solver then optimises
    with the bound instead of having it imposed afterwards, and the counter stays at zero.

    Errors and fallbacks
    --------------------
    Invalid settings raise TypeError / ValueError naming the argument at construction; an
    observation or a state that is not finite, or a state that does not match the problem's,
    raises ValueError at ``predict``, and so does a guess from ``initial_guess`` that
    :func:`solve_ocp` rejects (the message names ``initial_guess``). A failed solve is not
    an error: the decision falls back to the last successful plan at the current time, else
    to u_d, and ``logs`` records it (:attr:`DecisionLog.fallbacks`). After
    ``fallback_warning_after`` consecutive failed solves the policy issues one
    :class:`PersistentFallbackWarning` for that sub-environment and episode and counts it in
    :attr:`DecisionLog.fallback_warnings` (:attr:`fallback_warnings` sums them).

    Attributes
    ----------
    logs : list of DecisionLog
        One per sub-environment, accumulated over episodes since construction.
    """

    def __init__(
        self,
        problem: OptimalControlProblem | Callable,
        *,
        control_dt: float,
        to_action: Callable | None = None,
        action_low=-1.0,
        action_high=1.0,
        state_from_obs: Callable | None = None,
        initial_guess: tuple | Callable | None = None,
        degree: int = 30,
        alpha: float = 0.94,
        beta: float | None = None,
        method: str = "newton",
        tol: float = 1e-7,
        max_iter: int = 50,
        max_tail_ratio: float = 0.25,
        delay: float | str = 0.0,
        time_unit_seconds: float | None = None,
        fallback_warning_after: int = DEFAULT_FALLBACK_WARNING_AFTER,
    ):
        if not callable(problem):  # an OptimalControlProblem is not callable, a factory is
            if not isinstance(problem, OptimalControlProblem):
                raise TypeError(
                    "problem must be an OptimalControlProblem or a factory "
                    f"problem(state, time), got {type(problem).__name__}"
                )
        if to_action is not None and not callable(to_action):
            raise TypeError(f"to_action must be callable, got {type(to_action).__name__}")
        if state_from_obs is not None and not callable(state_from_obs):
            raise TypeError(
                "state_from_obs must be None or a callable state_from_obs(observation) -> "
                f"state, got {type(state_from_obs).__name__}"
            )
        _check_initial_guess(initial_guess)
        low = float_array("action_low", action_low)
        high = float_array("action_high", action_high)
        if np.isnan(low).any() or np.isnan(high).any() or np.any(low > high):
            raise ValueError(
                f"action_low and action_high need low <= high, got {action_low!r} and "
                f"{action_high!r}"
            )
        if not (isinstance(control_dt, int | float | np.number) and control_dt > 0):
            raise ValueError(f"control_dt must be > 0, got {control_dt!r}")
        if not (
            isinstance(fallback_warning_after, int | np.integer) and fallback_warning_after >= 1
        ):
            raise ValueError(
                f"fallback_warning_after must be an integer >= 1, got {fallback_warning_after!r}"
            )
        if delay == "measured":
            if not (time_unit_seconds and time_unit_seconds > 0):
                raise ValueError('delay="measured" needs time_unit_seconds > 0')
        elif not (np.isfinite(delay) and delay >= 0):
            raise ValueError(f'delay must be >= 0 or "measured", got {delay!r}')
        self._problem = problem
        self.control_dt = float(control_dt)
        self.to_action = _unchanged if to_action is None else to_action
        self.action_low, self.action_high = low, high
        self.state_from_obs = state_from_obs
        self.initial_guess = initial_guess
        self.solver_options = dict(
            degree=degree,
            alpha=alpha,
            beta=alpha if beta is None else beta,
            method=method,
            tol=tol,
            max_iter=max_iter,
            max_tail_ratio=max_tail_ratio,
        )
        self.delay = delay
        self.time_unit_seconds = time_unit_seconds
        self.fallback_warning_after = int(fallback_warning_after)
        self._subenvs: list[_SubEnvState] = []
        self.logs: list[DecisionLog] = []

    @classmethod
    def for_action_space(
        cls, problem: OptimalControlProblem | Callable, action_space, **options
    ) -> "RecedingHorizonPolicy":
        """The policy for an environment's Box action space (e.g. ``env.action_space``):
        ``action_low`` / ``action_high`` are its ``low`` / ``high``, so that actions are clipped
        to what the environment accepts and not to the default [-1, 1]. ``options`` are the
        constructor's other arguments (``control_dt`` among them)."""
        if not (hasattr(action_space, "low") and hasattr(action_space, "high")):
            raise TypeError(
                "action_space must be a Box-like space with low and high bounds, got "
                f"{type(action_space).__name__}"
            )
        for name in ("action_low", "action_high"):
            if name in options:
                raise TypeError(f"for_action_space takes {name} from action_space, not as option")
        low = np.asarray(action_space.low, dtype=float)
        high = np.asarray(action_space.high, dtype=float)
        return cls(problem, action_low=low, action_high=high, **options)

    @property
    def clipped_actions(self) -> int:
        """Decisions whose action was clipped to the action bounds, over sub-environments and
        episodes (see "Actions")."""
        return sum(log.clipped_actions for log in self.logs)

    @property
    def fallback_warnings(self) -> int:
        """:class:`PersistentFallbackWarning` issued so far, over sub-environments and episodes."""
        return sum(log.fallback_warnings for log in self.logs)

    def diagnostics(self) -> Diagnostics:
        """Failed solves and fallbacks over every sub-environment and episode so far."""
        return Diagnostics(
            sum(log.failures for log in self.logs), sum(log.fallbacks for log in self.logs)
        )

    def _problem_at(self, observation, time_now):
        if isinstance(self._problem, OptimalControlProblem):
            return self._problem
        return self._problem(observation, time_now)

    def _solve(self, problem, sub: _SubEnvState, log: DecisionLog, state):
        """Solve from ``state`` at the sub-env's clock; the new plan (None on failure).

        Without a plan covering the current time the solve starts from ``initial_guess``; a
        warm-started solve that fails is solved again from it, once (``log.retries``)."""
        guess = sub.plan if sub.plan is not None and sub.plan.t[-1] > sub.time else None
        start = time.perf_counter()
        if guess is None and self.initial_guess is not None:
            guess = self._cold_guess(problem, state, sub.time)
        result = solve_ocp(problem, state, sub.time, guess=guess, **self.solver_options)
        iterations = result.iterations
        if not result.success and isinstance(guess, OCPResult) and self.initial_guess is not None:
            log.retries += 1
            cold = self._cold_guess(problem, state, sub.time)
            result = solve_ocp(problem, state, sub.time, guess=cold, **self.solver_options)
            iterations += result.iterations
        latency = time.perf_counter() - start
        log.latency.append(latency)
        log.iterations.append(iterations)
        log.status.append(result.status)
        return (result if result.success else None), latency

    def _cold_guess(self, problem, state, time_now):
        """``initial_guess`` (called if it is a callable) as nodal values, checked: a guess
        solve_ocp would reject raises here, naming ``initial_guess``."""
        guess = self.initial_guess
        if callable(guess):
            guess = guess(state.copy(), time_now)
            _check_initial_guess(guess, returned=True)
        k, n, m = self.solver_options["degree"] + 1, problem.n_states, problem.n_controls
        shapes = ((k, n), (k, m), (k, n))
        return tuple(
            guess_part(f"{name} (from initial_guess)", value, shape)
            for name, value, shape in zip(("x", "u", "lam"), guess, shapes, strict=False)
        )

    def _state_of(self, observation):
        """The plant state an observation row describes (``state_from_obs``), checked."""
        if self.state_from_obs is None:
            return observation
        state = float_array("state_from_obs(observation)", self.state_from_obs(observation))
        if state.ndim != 1 or not np.all(np.isfinite(state)):
            raise ValueError(
                "state_from_obs(observation) must return a finite state of shape (n,), got "
                f"{state!r} from the observation {observation!r}"
            )
        return state

    def _step(self, sub: _SubEnvState, log: DecisionLog, observation):
        """One decision for one sub-environment: the control to apply now."""
        state = self._state_of(observation)
        problem = self._problem_at(state, sub.time)
        if state.shape != (problem.n_states,):
            source = (
                "observation must be" if self.state_from_obs is None else "state_from_obs must give"
            )
            raise ValueError(
                f"{source} the plant state of shape ({problem.n_states},) (one row per "
                f"sub-environment), got a row of shape {state.shape}"
            )
        plan, latency = self._solve(problem, sub, log, state)
        self._count_failure(sub, log, plan is None)
        sub.pending.append((sub.time + self._delay_of(latency), plan))
        while sub.pending and sub.pending[0][0] <= sub.time + 1e-12:
            _, ready = sub.pending.pop(0)
            if ready is not None:
                sub.plan = ready
        if sub.plan is not None and sub.plan.t[-1] >= sub.time:
            if sub.plan is plan:
                log.applied.append("solved")
            else:
                log.applied.append("delayed" if plan is not None else "previous plan")
            if sub.time == sub.plan.t[0]:
                # The plan's first node: the interpolation's unit row gives its control exactly.
                return sub.plan.u[0].copy()
            return sub.plan.interpolate(sub.time)[1]
        log.applied.append("u_d" if plan is None else "waiting")
        return np.asarray(problem.u_desired(np.array([sub.time])), dtype=float)[0]

    def _count_failure(self, sub: _SubEnvState, log: DecisionLog, failed: bool) -> None:
        """Track consecutive failed solves; warn once per episode past the threshold."""
        sub.consecutive_failures = sub.consecutive_failures + 1 if failed else 0
        if sub.warned or sub.consecutive_failures < self.fallback_warning_after:
            return
        sub.warned = True
        log.fallback_warnings += 1
        last = log.status[-1]
        warnings.warn(
            f"RecedingHorizonPolicy: {sub.consecutive_failures} consecutive solves failed "
            f"(last status {last}) at t = {sub.time:.6g}; it is applying fallbacks (the previous "
            "plan or u_d), not plans. Check that the observation is the plant's state in the "
            "model's units (not normalised) and that the model fits the plant.",
            PersistentFallbackWarning,
            stacklevel=4,
        )

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """Actions for a batch of observations (rows) or a single one; SB3's signature.

        ``episode_start[i]`` true resets sub-environment i: clock to zero, no warm start.
        ``state`` is returned unchanged (the warm starts are kept inside the policy).
        """
        if isinstance(observation, str | bytes):
            raise TypeError(f"observation must be numeric, got {observation!r}")
        obs = np.asarray(observation, dtype=float)
        if obs.ndim not in (1, 2):
            raise ValueError(
                f"observation must be a state (n,) or a batch of states (k, n), got {obs.shape}"
            )
        single = obs.ndim == 1
        rows = obs[None, :] if single else obs
        if not np.all(np.isfinite(rows)):
            raise ValueError("observation contains NaN or inf")
        while len(self._subenvs) < len(rows):
            self._subenvs.append(_SubEnvState())
            self.logs.append(DecisionLog())
        starts = (
            np.zeros(len(rows), bool)
            if episode_start is None
            else np.broadcast_to(np.asarray(episode_start, bool), (len(rows),))
        )
        actions = []
        for i, row in enumerate(rows):
            if starts[i]:
                self._subenvs[i] = _SubEnvState()
            u = self._step(self._subenvs[i], self.logs[i], row)
            action = self.to_action(u)
            # np.clip's result, without its dispatch cost (NaN passes through both alike).
            if np.any((action < self.action_low) | (action > self.action_high)):
                self.logs[i].clipped_actions += 1
            actions.append(np.minimum(np.maximum(action, self.action_low), self.action_high))
            self._subenvs[i].time += self.control_dt
        actions = np.array(actions, dtype=np.float32)
        return (actions[0] if single else actions), state

    def _delay_of(self, latency):
        if self.delay == 0.0:  # no delay: the usual case, without the rounding below
            return 0.0
        if self.delay == "measured":
            delay = latency / self.time_unit_seconds
        else:
            delay = float(self.delay)
        # A decision is usable from the first sample at or after it is ready.
        return np.ceil(delay / self.control_dt - 1e-9) * self.control_dt
