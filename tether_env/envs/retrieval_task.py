"""The retrieval task both tether environments pose, single and batched.

:class:`RetrievalTask`: the paper's retrieval objective, the action <-> tension map, the episode
timing and the termination tests, all vectorised.
"""

import math
from collections.abc import Callable, Sequence

import numpy as np

from tether_env.envs.episode_end import EPISODE_END
from tether_env.envs.validation import (
    matrix,
    numeric_array,
    real_number,
)
from tether_env.physics.tether_units import TetherParameters

__all__ = [
    "DEFAULT_U_MAX",
    "END_CODE",
    "FAILURE_REASONS",
    "MAX_EPISODE_STEPS",
    "TERMINATION_REASONS",
    "RetrievalTask",
]

MAX_EPISODE_STEPS = 10**9
"""Most steps an episode may have: beyond, ``control_dt`` is a mistake (e.g. a denormal)."""
DEFAULT_U_MAX = 8.0
"""Largest commandable nondimensional tension (102 N at the defaults): the hold tension at
20 km is ~3.06 and the feedback-linearised baseline law peaks at 5.85 on the
nominal retrieval, so 8 leaves margin."""

FAILURE_REASONS = ("diverged", "reeled_in", "tumbling", "overdeployed")
"""``info["termination_reason"]`` of an episode in which the tether was lost."""
TERMINATION_REASONS = (None, *FAILURE_REASONS, EPISODE_END)
"""``info["termination_reason"]`` values, indexed by :meth:`RetrievalTask.failure_codes` (0
while running, 1-4 the failures) and :data:`END_CODE`."""
END_CODE = TERMINATION_REASONS.index(EPISODE_END)


class RetrievalTask:
    """Objective, action map, timing and termination of the retrieval task (vectorised).

    Parameters
    ----------
    control_dt : float
        Control sample (nondimensional time), default 0.01 (8.84 s).
    episode_time : float
        Episode length (nondimensional time), default 4 pi (two orbits). The last step is
        shortened so that the episode covers exactly ``[0, episode_time]``.
    u_max : float
        Tension at action +1 (action -1 is zero tension).
    Q, R, S_f, u_desired, x_target
        The objective J = 1/2 (x_N - x_f)' S_f (x_N - x_f)
        + 1/2 int [(x - x_f)' Q (x - x_f) + R (u - u_d)^2] dtau; defaults are the paper's:
        Q = I, R = 1, S_f = diag(1, 1, 10, 1), u_d = 0.15, x_f = (0, 0, 0.05, 0).
    min_length : float
        The tether is lost (terminated, ``"reeled_in"``) when Lambda <= min_length.
    max_length : float
        Terminated (``"overdeployed"``) when Lambda >= max_length, default 1.5 (30 km): the
        reel has paid out more tether than it holds. Without it a slack-tension policy drifts
        outward for the whole episode at an unbounded cost.
    max_libration : float
        Terminated (``"tumbling"``) when |theta| > max_libration [rad], default pi/2.
    termination_penalty : float
        Extra cost charged when the tether is lost, on top of the terminal cost and of the
        state cost of the remaining time at the failing step's rate: the cheapest way of
        flying on in the state it failed in (at u = u_d), so that losing the tether early never
        saves cost. A diverged state is charged only the penalty (its cost is not finite).
    parameters : TetherParameters or None
        Physical data of the true plant (the paper's by default).
    """

    def __init__(
        self,
        control_dt: float = 0.01,
        episode_time: float = 4.0 * math.pi,
        u_max: float = DEFAULT_U_MAX,
        Q: np.ndarray | None = None,
        R: float = 1.0,
        S_f: np.ndarray | None = None,
        u_desired: float = 0.15,
        x_target: Sequence[float] | None = None,
        min_length: float = 0.01,
        max_length: float = 1.5,
        max_libration: float = 0.5 * math.pi,
        termination_penalty: float = 100.0,
        parameters: TetherParameters | None = None,
    ):
        control_dt = real_number(control_dt, "control_dt", low=0.0, low_inclusive=False)
        episode_time = real_number(episode_time, "episode_time", low=control_dt)
        u_max = real_number(u_max, "u_max", low=0.0, low_inclusive=False)
        self.control_dt = control_dt
        self.episode_time = episode_time
        steps = self.episode_time / self.control_dt
        if not steps <= MAX_EPISODE_STEPS:
            raise ValueError(
                f"episode_time / control_dt must be at most {MAX_EPISODE_STEPS:,} steps, got "
                f"{episode_time!r} / {control_dt!r}"
            )
        self.n_steps = math.ceil(steps - 1e-9)
        self.u_max = u_max
        self.Q = np.eye(4) if Q is None else matrix(Q, "Q", (4, 4))
        self.R = real_number(R, "R", low=0.0)
        self.S_f = np.diag([1.0, 1.0, 10.0, 1.0]) if S_f is None else matrix(S_f, "S_f", (4, 4))
        self.u_desired = real_number(u_desired, "u_desired")
        self.x_target = (
            np.array((0.0, 0.0, 0.05, 0.0))
            if x_target is None
            else matrix(x_target, "x_target", (4,))
        )
        self.min_length = real_number(min_length, "min_length")
        self.max_length = real_number(max_length, "max_length")
        if not self.max_length > self.min_length:
            raise ValueError(f"need max_length > min_length, got {max_length} <= {min_length}")
        self.max_libration = real_number(max_libration, "max_libration", low=0.0)
        self.termination_penalty = real_number(termination_penalty, "termination_penalty")
        self.parameters = TetherParameters() if parameters is None else parameters
        self.state_cost = self._make_state_cost()

    def _make_state_cost(self) -> Callable:
        """1/2 (x - x_f)' Q (x - x_f) as a function of the four components (floats or arrays)."""
        q = 0.5 * (self.Q + self.Q.T)
        t0, t1, t2, t3 = (float(v) for v in self.x_target)
        if np.count_nonzero(q - np.diag(np.diag(q))) == 0:
            q0, q1, q2, q3 = (0.5 * float(v) for v in np.diag(q))

            def diagonal_cost(theta, rate, lam, lam_rate):
                d0, d1, d2, d3 = theta - t0, rate - t1, lam - t2, lam_rate - t3
                return q0 * d0 * d0 + q1 * d1 * d1 + q2 * d2 * d2 + q3 * d3 * d3

            return diagonal_cost
        terms = [
            (i, j, (0.5 if i == j else 1.0) * float(q[i, j]))
            for i in range(4)
            for j in range(i, 4)
            if q[i, j] != 0.0
        ]

        def quadratic_cost(theta, rate, lam, lam_rate):
            d = (theta - t0, rate - t1, lam - t2, lam_rate - t3)
            return sum(w * d[i] * d[j] for i, j, w in terms)

        return quadratic_cost

    def action_to_tension(self, action):
        """Normalised action in [-1, 1] -> nondimensional tension in [0, u_max] (vectorised)."""
        return (np.asarray(action, dtype=float) + 1.0) * (0.5 * self.u_max)

    def tension_to_action(self, u):
        """Nondimensional tension -> normalised action (vectorised; not clipped)."""
        return np.asarray(u, dtype=float) * (2.0 / self.u_max) - 1.0

    def control_cost_rate(self, u):
        """1/2 R (u - u_d)^2, the control part of the running cost density."""
        du = u - self.u_desired
        return 0.5 * self.R * du * du

    def terminal_cost(self, x) -> np.ndarray | float:
        """1/2 (x - x_f)' S_f (x - x_f) for x of shape (..., 4)."""
        d = np.asarray(x, dtype=float) - self.x_target
        return 0.5 * np.einsum("...i,ij,...j->...", d, self.S_f, d)

    def failure_codes(self, theta, rate, lam, lam_rate) -> np.ndarray:
        """Index into :data:`TERMINATION_REASONS` for each plant (0: still running)."""
        return np.select(
            [
                ~np.isfinite(theta + rate + lam + lam_rate),
                lam <= self.min_length,
                np.abs(theta) > self.max_libration,
                lam >= self.max_length,
            ],
            [1, 2, 3, 4],
            0,
        )

    def ending_costs(self, codes, state_cost, control_cost, dt, x, time):
        """The cost charged on a step, vectorised over plants.

        ``codes``: :meth:`failure_codes`, or :data:`END_CODE` where the episode reached its
        end; ``state_cost`` and ``control_cost`` the objective's running cost over the step,
        ``dt`` the step's length, ``x`` the states after the step and ``time`` their time.
        Returns (step_cost, cost): the objective's share of the step (with the terminal cost
        where the episode ends; NaN for a diverged plant) and the cost charged (with the loss
        penalty and the remaining time's state cost, see :class:`RetrievalTask`).
        """
        step_cost = state_cost + control_cost
        with np.errstate(invalid="ignore"):
            objective = np.where(codes != 0, step_cost + self.terminal_cost(x), step_cost)
            remaining = np.maximum(self.episode_time - time, 0.0)
            lost = objective + self.termination_penalty + remaining * state_cost / dt
        cost = np.where((codes != 0) & (codes != END_CODE), lost, objective)
        diverged = codes == 1
        return (
            np.where(diverged, np.nan, objective),
            np.where(diverged, self.termination_penalty, cost),
        )

    def ending_cost(self, code: int, state_cost: float, control_cost: float, dt: float, x, time):
        """:meth:`ending_costs` for one plant in plain floats (~10x faster than numpy)."""
        if code == 1:
            return math.nan, self.termination_penalty
        step_cost = state_cost + control_cost
        if code == 0:
            return step_cost, step_cost
        objective = step_cost + float(self.terminal_cost(x))
        if code == END_CODE:
            return objective, objective
        remaining = max(self.episode_time - time, 0.0)
        return objective, objective + self.termination_penalty + remaining * state_cost / dt

    def failure_code(self, theta: float, rate: float, lam: float, lam_rate: float) -> int:
        """:meth:`failure_codes` for one plant in plain floats (~10x faster than numpy)."""
        if not math.isfinite(theta + rate + lam + lam_rate):
            return 1
        if lam <= self.min_length:
            return 2
        if abs(theta) > self.max_libration:
            return 3
        return 4 if lam >= self.max_length else 0

    def validate_actions(self, action, batch_shape: tuple) -> tuple[np.ndarray, np.ndarray]:
        """Check actions: returns (actions as float array of ``batch_shape``, clipped copy).

        Raises TypeError on a non-numeric action (e.g. a string), ValueError on a non-finite
        action or on a wrong size.
        """
        a = numeric_array(action, "action")
        if a.size != math.prod(batch_shape):
            raise ValueError(f"action must have {math.prod(batch_shape)} element(s), got {a.shape}")
        a = a.reshape(batch_shape)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {action!r}")
        return a, np.clip(a, -1.0, 1.0)

    def validate_action(self, action) -> float:
        """Check one plant's action of one element: returns it as a float (not clipped).

        Raises TypeError on a non-numeric action (e.g. a string), ValueError on a non-finite
        action or on a wrong size.
        """
        a = numeric_array(action, "action")
        if a.size != 1:
            raise ValueError(f"action must have 1 element, got shape {a.shape}")
        value = a.item()
        if not math.isfinite(value):
            raise ValueError(f"action must be finite, got {action!r}")
        return value
