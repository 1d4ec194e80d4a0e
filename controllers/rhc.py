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

    @property
    def failures(self) -> int:
        return sum(1 for s in self.status if s != 0)

    @property
    def fallbacks(self) -> int:
        """Decisions whose solve failed, so that the previous plan or u_d was applied."""
        return sum(1 for a in self.applied if a in ("previous plan", "u_d"))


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
        The prior model and objective over one horizon, or a factory ``problem(observation,
        time) -> OptimalControlProblem`` called at every decision (for models whose parameters
        change, e.g. from an estimator).
    control_dt : float
        Sample period (the problem's time unit); the policy's clock advances by it per call.
    to_action : callable
        Maps the solver's control (array (m,)) to the environment's action (for the tether
        environments, their ``tension_to_action``). Actions are clipped to ``action_low`` /
        ``action_high``.
    action_low, action_high : float or array
        Bounds of the environment's action space (default [-1, 1]).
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
    The observation is taken as the plant's state, in the units of the problem's dynamics:
    it is the initial condition x0 of every solve. Do not put an observation normalisation
    (e.g. ``gymnasium.wrappers.NormalizeObservation``) or any other transformation of the
    state between the environment and this policy: the solves then start from a state the
    model does not describe, fail or steer the wrong plant, and the policy falls back.

    Errors and fallbacks
    --------------------
    Invalid settings raise ValueError at construction; an observation that is not finite or
    does not match the problem's state raises ValueError at ``predict``. A failed solve is not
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
        to_action: Callable,
        action_low=-1.0,
        action_high=1.0,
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
                    f"problem(observation, time), got {type(problem).__name__}"
                )
        if not callable(to_action):
            raise TypeError(f"to_action must be callable, got {type(to_action).__name__}")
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
        self.to_action = to_action
        self.action_low, self.action_high = action_low, action_high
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

    def _solve(self, problem, sub: _SubEnvState, log: DecisionLog, observation):
        """Solve from ``observation`` at the sub-env's clock; the new plan (None on failure)."""
        warm = sub.plan if sub.plan is not None and sub.plan.t[-1] > sub.time else None
        start = time.perf_counter()
        result = solve_ocp(problem, observation, sub.time, guess=warm, **self.solver_options)
        latency = time.perf_counter() - start
        log.latency.append(latency)
        log.iterations.append(result.iterations)
        log.status.append(result.status)
        return (result if result.success else None), latency

    def _step(self, sub: _SubEnvState, log: DecisionLog, observation):
        """One decision for one sub-environment: the control to apply now."""
        problem = self._problem_at(observation, sub.time)
        if observation.shape != (problem.n_states,):
            raise ValueError(
                f"observation must be the plant state of shape ({problem.n_states},) (one row "
                f"per sub-environment), got a row of shape {observation.shape}"
            )
        plan, latency = self._solve(problem, sub, log, observation)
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
            # np.clip's result, without its dispatch cost (NaN passes through both alike).
            actions.append(
                np.minimum(np.maximum(self.to_action(u), self.action_low), self.action_high)
            )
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
