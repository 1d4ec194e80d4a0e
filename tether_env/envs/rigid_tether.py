"""Tethered-subsatellite retrieval with the rigid, massless rod model (Williams' eq. 28)."""

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from tether_env.envs.retrieval_task import END_CODE, TERMINATION_REASONS, RetrievalTask
from tether_env.envs.tether_base import STATE_BOUND, TetherRetrievalEnv
from tether_env.envs.validation import (
    check_reset_options,
    positive_integer,
    reset_mask,
    state_std,
    state_vector,
)
from tether_env.physics.rigid_tether import rk4_sample

__all__ = ["RigidTetherRetrievalEnv", "RigidTetherRetrievalVectorEnv"]


class RigidTetherRetrievalEnv(TetherRetrievalEnv):
    """Retrieve a subsatellite on a rigid, massless tether by tension control.

        ## Description

        A platform on a circular 400 km orbit reels in a 500 kg subsatellite on a tether. The tether
        is a massless inextensible rod of variable length in the orbital plane (Williams 2005,
        eq. 28, nondimensional: time tau = omega t, length Lambda = l / L with L = 20 km, tension
        u = T / (m omega^2 L), 12.80 N per unit):

            theta''  = -2 (theta' + 1) Lambda' / Lambda - 3 sin(theta) cos(theta)
            Lambda'' = Lambda [(theta' + 1)^2 + 3 cos^2(theta) - 1] - u

        theta is the libration angle from the local vertical (positive forward, along track).
        Retrieval is unstable under constant tension; the task is the paper's: from
        (0, 0, 1, 0) to x_f = (0, 0, 0.05, 0) (1 km) in two orbits.

        ## Action Space

        ``Box(-1, 1, (1,), float32)``: normalised tension, mapped affinely to u in [0, u_max]
        (a tether cannot push); ``action_to_tension`` / ``tension_to_action`` convert both ways.
        Out-of-range actions are clipped and flagged (``info["action_clipped"]``; below -1 also
        ``info["negative_tension_requested"]``); NaN or inf raise ValueError.

        ## Observation Space

        ``"state"`` (default): ``Box(float64)`` of (theta, theta', Lambda, Lambda'), bounds
        +-(pi, 20, 4, 20) (generous: only a terminating step can leave them).
        ``"measurement"``: (range, line of sight, reel length, reel rate), noisy, see
        :func:`tether_env.envs.tether_base.default_sensors`.

        ## Rewards

        Minus the paper's cost over the step,
        1/2 int [(x - x_f)' Q (x - x_f) + R (u - u_d)^2] dtau (Q = I, R = 1, u_d = 0.15), integrated
        by the same RK4 stages as the state, and at the last step also minus
        1/2 (x_N - x_f)' S_f (x_N - x_f) with S_f = diag(1, 1, 10, 1): the undiscounted return of a
        complete episode is exactly -J. Losing the tether costs ``termination_penalty`` (100) more,
    plus the state cost of the remaining time at the failing step's rate (the cheapest way of flying
    on in the state it failed in), so that ending an episode early never saves cost.

        ## Starting State

        (0, 0, 1, 0), or ``options={"initial_state": x0}``, plus Gaussian perturbations of std
        ``initial_state_std`` drawn from ``np_random`` when configured (default none).

        ## Episode End

        Terminated at ``episode_time`` (4 pi, 1257 steps at the default sample; the last step is
        shortened to end exactly there) with ``info["termination_reason"] == "episode_end"``: the
        task's end, where its terminal cost is charged, is a terminal state and not a time limit
        (:mod:`tether_env.envs.episode_end`). Terminated earlier when the tether is lost: Lambda <=
        ``min_length`` (0.01; ``"reeled_in"``), |theta| > ``max_libration`` (90 deg;
        ``"tumbling"``), Lambda >= ``max_length`` (1.5; ``"overdeployed"``: more tether paid out
        than the reel holds) or a non-finite state (``"diverged"``). Never truncated.

        ## Arguments

        ``gym.make("tether_env/RigidTetherRetrieval-v0", render_mode=None, observation="state",
        control_dt=0.01, episode_time=4*pi, u_max=8.0, substeps=1, initial_state=None,
        initial_state_std=None, sensors=None, faults=(), Q=None, R=1.0, S_f=None,
        u_desired=0.15, x_target=None, min_length=0.01, max_length=1.5, max_libration=pi/2,
        termination_penalty=100.0, parameters=None)``. ``substeps``: RK4 steps per sample (one is
        accurate to ~1e-10 per sample at the default 0.01). ``parameters``
        (:class:`TetherParameters`) sets the orbit and the force unit of ``info["tension_N"]``.
        ``faults``: :class:`tether_env.faults.Fault` specs (onsets in seconds) on the actuator
        ``"reel"`` (the applied tension becomes k u + b, clipped to [0, u_max]) and on the sensors.

        ``info``: ``state`` (true), ``time`` (τ), ``tension`` (applied, nondimensional),
        ``commanded_tension``, ``tension_N``, ``termination_reason`` (None while it runs),
        ``action_clipped``, ``negative_tension_requested``, ``slack`` (zero tension), ``step_cost``
        (the objective's share of this step: running cost, plus the terminal cost on the last step;
        the reward is −step_cost, minus the loss charges when the tether is lost), and with faults
        ``faults`` and ``sensor_valid``.

        ## Version History

        * v0: initial version; ``episode_time`` (was ``episode_length``) and ``info["step_cost"]``
          (was ``info["cost"]``, which included the termination penalty) name what both plant
          families share. The end at ``episode_time`` is a termination (``"episode_end"``; it was
          a truncation, so learners bootstrapped past the terminal cost), and losing the tether
          also charges the remaining time's state cost (it was cheaper than flying on badly:
          paying out at zero tension cost 113, holding the tension 61, tumbling up to 165).
    """

    def __init__(self, render_mode: str | None = None, substeps: int = 1, **kwargs: Any):
        super().__init__(render_mode=render_mode, **kwargs)
        self.substeps = positive_integer(substeps, "substeps")

    def _reset_plant(self, x0: np.ndarray) -> None:
        self._state = tuple(float(v) for v in x0)

    def _advance(self, u: float, dt: float) -> tuple[float, bool]:
        try:
            self._state, cost = rk4_sample(self._state, u, dt, self.substeps, self.state_cost)
        except (ZeroDivisionError, OverflowError, ValueError):  # math: inf or nan reached
            self._state, cost = (math.nan,) * 4, math.nan
        return cost, u == 0.0


class RigidTetherRetrievalVectorEnv(RetrievalTask, VectorEnv):
    """``num_envs`` rigid-tether retrievals stepped together in numpy (the vector entry point).

    Same task, spaces (batched), reward and termination as :class:`RigidTetherRetrievalEnv`,
    with the full state as observation. Autoreset is ``NEXT_STEP``: the step after an episode
    ends resets that sub-environment (its action is ignored, its reward is 0). ``info`` holds
    arrays over the sub-environments; ``info["termination_reason"]`` is an object array of
    str or None.

    ``gym.make_vec("tether_env/RigidTetherRetrieval-v0", num_envs=K,
    vectorization_mode="vector_entry_point", **kwargs)``; the keyword arguments are those of
    the single environment except ``observation``, ``sensors``, ``faults`` and
    ``render_mode`` (full state only, no faults, no rendering: for training and sweeps).
    ``reset(options={"initial_state": x0})`` takes one start (4,) for all or one per
    sub-environment (num_envs, 4); ``reset(options={"reset_mask": mask})`` restarts only the
    sub-environments where the bool array ``mask`` is True (Gymnasium's partial reset; with
    ``initial_state``, those take their rows of it), cancelling their pending autoreset.

    Errors: as the single environment (a non-numeric action raises TypeError, a non-finite one
    or a wrong count ValueError, an unknown reset option ValueError); stepping past the end of
    an episode is the autoreset above, not an error.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        render_mode: str | None = None,
        initial_state: Sequence[float] | None = None,
        initial_state_std: Sequence[float] | None = None,
        substeps: int = 1,
        **task_kwargs: Any,
    ):
        RetrievalTask.__init__(self, **task_kwargs)
        if render_mode is not None:
            raise ValueError("the batched rigid tether environment does not render")
        self.num_envs = positive_integer(num_envs, "num_envs")
        self.render_mode = None
        self.substeps = positive_integer(substeps, "substeps")
        self.initial_state = (
            np.array((0.0, 0.0, 1.0, 0.0))
            if initial_state is None
            else state_vector(initial_state, "initial_state")
        )
        self.initial_state_std = state_std(initial_state_std)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.single_observation_space = spaces.Box(-STATE_BOUND, STATE_BOUND, dtype=np.float64)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._x = np.tile(self.initial_state, (self.num_envs, 1))
        self._start = self._x.copy()
        self._time = np.zeros(self.num_envs)
        self._steps = np.zeros(self.num_envs, dtype=np.int64)
        self._prev_done = np.zeros(self.num_envs, dtype=bool)

    def _draw_start(self, mask: np.ndarray) -> None:
        count = int(mask.sum())
        start = self._start[mask]
        if self.initial_state_std is not None:
            start = start + self.initial_state_std * self.np_random.standard_normal((count, 4))
        self._x[mask] = start
        self._time[mask] = 0.0
        self._steps[mask] = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        options = dict(options) if isinstance(options, dict) else options
        mask = reset_mask(
            options.pop("reset_mask", None) if isinstance(options, dict) else None, self.num_envs
        )
        options = check_reset_options(options, ("initial_state",))
        super().reset(seed=seed)
        start = self.initial_state
        if "initial_state" in options:
            start = state_vector(
                options["initial_state"], 'options["initial_state"]', rows=self.num_envs
            )
        self._start[mask] = np.broadcast_to(start, (self.num_envs, 4))[mask]
        self._draw_start(mask)
        drawn = self._x[mask]
        lengths = drawn[:, 2]
        if not (
            np.all(np.isfinite(drawn))
            and np.all(lengths > self.min_length)
            and np.all(lengths < self.max_length)
        ):
            raise ValueError(
                "initial_state must be finite with min_length < Lambda < max_length (after the "
                f"initial_state_std perturbation), got {drawn.tolist()}"
            )
        self._prev_done[mask] = False
        return self._x.copy(), {"state": self._x.copy(), "time": self._time.copy()}

    def step(self, actions):
        raw, clipped = self.validate_actions(actions, (self.num_envs,))
        u = (clipped + 1.0) * (0.5 * self.u_max)
        dt = np.minimum(self.control_dt, self.episode_time - self._time)
        with np.errstate(all="ignore"):  # a diverging plant is reported, not warned about
            x_next, state_cost = rk4_sample(
                tuple(self._x.T), u, dt, self.substeps, self.state_cost, np.sin, np.cos
            )
            self._x = np.stack(x_next, axis=1)
            self._time += dt
            self._steps += 1
            codes = self.failure_codes(*x_next)
            codes = np.where((codes == 0) & (self._steps >= self.n_steps), END_CODE, codes)
            terminated = codes != 0  # the task's end included: see the single environment
            truncated = np.zeros(self.num_envs, dtype=bool)
            step_cost, cost = self.ending_costs(
                codes, state_cost, self.control_cost_rate(u) * dt, dt, self._x, self._time
            )
        reasons = np.array([TERMINATION_REASONS[c] for c in codes], dtype=object)
        if self._prev_done.any():
            self._draw_start(self._prev_done)
            cost[self._prev_done] = 0.0
            step_cost[self._prev_done] = 0.0
            terminated[self._prev_done] = False
            truncated[self._prev_done] = False
            reasons[self._prev_done] = None
        self._prev_done = terminated | truncated
        info = {
            "state": self._x.copy(),
            "time": self._time.copy(),
            "tension": u,
            "tension_N": u * self.parameters.force_unit,
            "termination_reason": reasons,
            "action_clipped": raw != clipped,
            "negative_tension_requested": raw < -1.0,
            "slack": u == 0.0,
            "step_cost": step_cost,
        }
        return self._x.copy(), -cost, terminated, truncated, info
