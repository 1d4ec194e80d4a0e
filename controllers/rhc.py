"""Receding-horizon control with the pseudospectral solver, as an SB3-style policy.

At every sample the policy solves the optimal control problem of its prior model over
[t, t + T] from the observed state, warm-started from its previous solution (which
:func:`~controllers.pseudospectral.solve_ocp` interpolates at the new nodes: the previous plan
shifted by one sample), and applies the converged control at the current time (Williams, step 5).
"""

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from controllers.pseudospectral import OCPResult, OptimalControlProblem, solve_ocp

__all__ = ["DecisionLog", "RecedingHorizonPolicy"]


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
    ):
        if not control_dt > 0:
            raise ValueError(f"control_dt must be > 0, got {control_dt!r}")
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
        self._subenvs: list[_SubEnvState] = []
        self.logs: list[DecisionLog] = []

    @classmethod
    def for_tether(cls, env, *, horizon: float = 2.0, **options):
        """The paper's retrieval controller for a tether environment: its objective (Q, R,
        S_f, x_f, u_d), sample and action map, the rigid-rod prior model, horizon T = 2."""
        from controllers.tether_problems import retrieval_problem

        task = env.unwrapped
        problem = retrieval_problem(
            horizon=horizon,
            Q=task.Q,
            R=task.R,
            S_f=task.S_f,
            x_target=task.x_target,
            u_desired=task.u_desired,
        )
        return cls(
            problem,
            control_dt=task.control_dt,
            to_action=task.tension_to_action,
            **options,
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
        plan, latency = self._solve(problem, sub, log, observation)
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
            return sub.plan.interpolate(sub.time)[1]
        log.applied.append("u_d" if plan is None else "waiting")
        return np.asarray(problem.u_desired(np.array([sub.time])), dtype=float)[0]

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """Actions for a batch of observations (rows) or a single one; SB3's signature.

        ``episode_start[i]`` true resets sub-environment i: clock to zero, no warm start.
        ``state`` is returned unchanged (the warm starts are kept inside the policy).
        """
        obs = np.asarray(observation, dtype=float)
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
            actions.append(np.clip(self.to_action(u), self.action_low, self.action_high))
            self._subenvs[i].time += self.control_dt
        actions = np.array(actions, dtype=np.float32)
        return (actions[0] if single else actions), state

    def _delay_of(self, latency):
        if self.delay == "measured":
            delay = latency / self.time_unit_seconds
        else:
            delay = float(self.delay)
        # A decision is usable from the first sample at or after it is ready.
        return np.ceil(delay / self.control_dt - 1e-9) * self.control_dt
