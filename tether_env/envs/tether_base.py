"""Gymnasium plumbing shared by the tether retrieval environments (rigid and flexible plants).

:class:`TetherRetrievalEnv` is the single-plant ``gym.Env`` built on the task both the single
and the batched environments pose (:class:`~tether_env.envs.retrieval_task.RetrievalTask`); a
plant subclass supplies only the physics hooks (``_reset_plant``, ``_advance``,
``_plant_info``, ``_tether_points``). :class:`~tether_env.envs.tether_render.TetherRenderer`
draws the tether's shape in the orbital frame beside the histories of Lambda, theta and tension.
"""

import math
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tether_env.envs.retrieval_task import END_CODE, TERMINATION_REASONS, RetrievalTask
from tether_env.envs.tether_render import TetherRenderer
from tether_env.envs.validation import (
    ResetNeeded,
    check_reset_options,
    state_std,
    state_vector,
)
from tether_env.faults import FaultSchedule
from tether_env.physics.tether_units import TetherParameters
from tether_env.sensors import Sensor, SensorSuite

__all__ = ["STATE_BOUND", "TetherRetrievalEnv", "default_sensors"]

STATE_BOUND = np.array((math.pi, 20.0, 4.0, 20.0))
"""Observation-space half-widths of (theta, theta', Lambda, Lambda'), far outside any
non-terminated state (|theta| <= pi/2, Lambda <= ~1.1, rates of order 1)."""

_SENSOR_BOUNDS = {
    "range": (0.0, 4.0),
    "line_of_sight": (-math.pi, math.pi),
    "reel_length": (0.0, 4.0),
    "reel_rate": (-20.0, 20.0),
}
_UNKNOWN_SENSOR_BOUND = (-1e3, 1e3)


def default_sensors(parameters: TetherParameters) -> tuple[Sensor, ...]:
    """The measurement suite of ``observation="measurement"`` (nondimensional readings).

    ================  =========================================  ==============================
    sensor            reads                                      noise (1 sigma)
    ================  =========================================  ==============================
    ``range``         platform-subsatellite distance / L          1 m
    ``line_of_sight`` in-plane angle of the subsatellite from     1 mrad (0.057 deg)
                      the local vertical [rad]
    ``reel_length``   deployed tether length / L (reel encoder)   0.5 m
    ``reel_rate``     d(deployed length)/d tau / L                1 mm/s
    ================  =========================================  ==============================

    All sample at every control step (8.84 s at the defaults); pass ``sensors=`` to the
    environment for other noise levels, biases or rates (``rate_hz`` in hertz of real time).
    """
    length = parameters.length
    speed = length * parameters.orbit_rate
    return (
        Sensor("range", noise_std=1.0 / length),
        Sensor("line_of_sight", noise_std=1e-3),
        Sensor("reel_length", noise_std=0.5 / length),
        Sensor("reel_rate", noise_std=1e-3 / speed),
    )


class TetherRetrievalEnv(RetrievalTask, gym.Env):
    """Single-plant retrieval environment; subclasses supply the plant (see module docstring).

    Keyword arguments of :class:`RetrievalTask`, plus:

    Parameters
    ----------
    render_mode : {"rgb_array", "human"} or None
    observation : {"state", "measurement"}
        ``"state"``: the true (theta, theta', Lambda, Lambda'); ``"measurement"``: the sensor
        readings (range, line of sight, reel length, reel rate), see :func:`default_sensors`.
    initial_state : array of 4 or None
        Start state (theta, theta', Lambda, Lambda'), default the paper's (0, 0, 1, 0);
        ``reset(options={"initial_state": ...})`` overrides it for one episode (the only
        reset option).
    initial_state_std : float, array of 4 or None
        Standard deviations of Gaussian perturbations added to the start state at each reset
        (drawn from ``np_random``); a scalar applies to every component; default none.
    sensors : sequence of Sensor or None
        The measurement suite (default :func:`default_sensors`).
    faults : sequence of tether_env.faults.Fault (or dicts)
        Scheduled faults (default none), onsets in seconds of real time: actuator faults on
        ``"reel"`` act on the tension (applied u = clip(k u_cmd + b, 0, u_max); the cost uses the
        applied u), sensor faults on the sensors by name (``observation="measurement"``).
        ``info["faults"]`` describes them; ``info["sensor_valid"]`` flags dropouts.

    Errors and fallbacks
    --------------------
    A non-numeric action (e.g. the string "0.5") raises TypeError, a non-finite one or one of
    the wrong size ValueError; out-of-range actions are clipped and flagged in ``info``. An
    unknown ``reset`` option raises ValueError listing the valid ones. Stepping after the
    episode has ended (terminated or truncated) raises :class:`ResetNeeded` (a RuntimeError)
    instead of charging the termination again: call ``reset`` first.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 30}

    def __init__(
        self,
        render_mode: str | None = None,
        observation: str = "state",
        initial_state: Sequence[float] | None = None,
        initial_state_std: Sequence[float] | None = None,
        sensors: Sequence[Sensor] | None = None,
        faults: Sequence = (),
        **task_kwargs: Any,
    ):
        RetrievalTask.__init__(self, **task_kwargs)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        if observation not in ("state", "measurement"):
            raise ValueError(f"observation must be 'state' or 'measurement', got {observation!r}")
        self.render_mode = render_mode
        self.observation = observation
        self.initial_state = (
            np.array((0.0, 0.0, 1.0, 0.0))
            if initial_state is None
            else state_vector(initial_state, "initial_state")
        )
        self.initial_state_std = state_std(initial_state_std)
        self.sensor_suite = SensorSuite(
            default_sensors(self.parameters) if sensors is None else sensors
        )
        layout, start = {}, 0
        for sensor in self.sensor_suite.sensors:
            layout[sensor.name] = slice(start, start + sensor.size)
            start += sensor.size
        self.fault_schedule = FaultSchedule(faults, actuators=("reel",), sensors=layout)
        self._sensor_valid = np.ones(len(layout), dtype=bool)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        if observation == "state":
            low, high = -STATE_BOUND, STATE_BOUND
        else:
            bounds = [
                _SENSOR_BOUNDS.get(s.name, _UNKNOWN_SENSOR_BOUND)
                for s in self.sensor_suite.sensors
                for _ in range(s.size)
            ]
            low, high = np.array(bounds).T
        self.observation_space = spaces.Box(low, high, dtype=np.float64)
        self._seed_root: np.random.SeedSequence | None = None
        self._state: tuple = tuple(self.initial_state)
        self._time = 0.0
        self._step_count = 0
        self._tension = 0.0
        self._episode_over = False
        self._renderer: TetherRenderer | None = None

    # ---- plant hooks -------------------------------------------------------------------------
    def _reset_plant(self, x0: np.ndarray) -> None:
        """Put the plant at rest-equivalent state ``x0`` and set ``self._state``."""
        raise NotImplementedError

    def _advance(self, u: float, dt: float) -> tuple[float, bool]:
        """Advance the plant by ``dt`` at tension ``u``; update ``self._state``.

        Returns the integral of :attr:`state_cost` over the step (on the true rigid-equivalent
        state) and whether the tether went slack at any time in the step.
        """
        raise NotImplementedError

    def _plant_info(self) -> dict:
        """Plant-specific ``info`` entries."""
        return {}

    def _tether_points(self) -> np.ndarray:
        """Points of the tether from the deployer to the subsatellite, shape (P, 2): (x, y)/L."""
        theta, _, lam, _ = self._state
        return np.array([[0.0, 0.0], [lam * math.cos(theta), lam * math.sin(theta)]])

    def _measurement_truth(self) -> dict:
        """True values read by the sensors."""
        theta, _, lam, lam_rate = self._state
        return {"range": lam, "line_of_sight": theta, "reel_length": lam, "reel_rate": lam_rate}

    # ---- gymnasium API -----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        options = check_reset_options(options, ("initial_state",))
        super().reset(seed=seed)
        if seed is not None or self._seed_root is None:
            self._seed_root = np.random.SeedSequence(seed)
        sensor_stream, fault_stream = self._seed_root.spawn(2)
        x0 = self.initial_state
        if "initial_state" in options:
            x0 = state_vector(options["initial_state"], 'options["initial_state"]')
        if self.initial_state_std is not None:
            x0 = x0 + self.initial_state_std * self.np_random.standard_normal(4)
        if not (np.all(np.isfinite(x0)) and self.min_length < x0[2] < self.max_length):
            raise ValueError(
                "initial_state must be finite with min_length < Lambda < max_length (after the "
                f"initial_state_std perturbation), got {x0}"
            )
        self.sensor_suite.reset(sensor_stream)
        self.fault_schedule.reset(fault_stream)
        self._time = 0.0
        self._step_count = 0
        self._episode_over = False
        self._reset_plant(x0)
        self._tension = float("nan")
        if self._renderer is not None:
            self._renderer.clear()
        self._record()
        observation = self._observe()
        return observation, self._info(None, False, False, False)

    def step(self, action):
        if self._episode_over:
            raise ResetNeeded(
                "the episode has ended (terminated or truncated); call reset() before step()"
            )
        a = self.validate_action(action)
        a_clipped = min(max(a, -1.0), 1.0)
        u = (a_clipped + 1.0) * (0.5 * self.u_max)
        if self.fault_schedule.faults:
            faults = self.fault_schedule.state(self._time / self.parameters.orbit_rate)
            u = min(max(faults.k[0] * u + faults.b[0], 0.0), self.u_max)
        dt = min(self.control_dt, self.episode_time - self._time)
        state_cost, slack = self._advance(u, dt)
        self._tension = u
        self._time += dt
        self._step_count += 1
        theta, rate, lam, lam_rate = self._state
        code = self.failure_code(theta, rate, lam, lam_rate)
        if code == 0 and self._step_count >= self.n_steps:
            code = END_CODE
        # The end of the task is a terminal state (its terminal cost is charged here), not a
        # time limit: nothing is left to bootstrap from.
        terminated, truncated = code != 0, False
        self._episode_over = terminated
        step_cost, cost = self.ending_cost(
            code, state_cost, self.control_cost_rate(u) * dt, dt, self._state, self._time
        )
        self._record()
        if self.render_mode == "human":
            self.render()
        observation = self._observe()
        info = self._info(TERMINATION_REASONS[code], a != a_clipped, slack, a < -1.0)
        info["commanded_tension"] = (a_clipped + 1.0) * (0.5 * self.u_max)
        info["step_cost"] = step_cost
        return observation, -cost, terminated, truncated, info

    def _observe(self) -> np.ndarray:
        if self.observation == "state":
            return np.array(self._state, dtype=np.float64)
        t_seconds = self._time / self.parameters.orbit_rate
        y = self.sensor_suite.measure(self._measurement_truth(), t_seconds)
        if self.fault_schedule.faults:
            y, _, self._sensor_valid = self.fault_schedule.corrupt(
                y, self.sensor_suite.fresh, t_seconds
            )
        return y

    def _info(self, reason, clipped: bool, slack: bool, negative_requested: bool) -> dict:
        info = {
            "state": np.array(self._state, dtype=np.float64),
            "time": self._time,
            "tension": self._tension,
            "tension_N": self._tension * self.parameters.force_unit,
            "termination_reason": reason,
            "action_clipped": clipped,
            "negative_tension_requested": negative_requested,
            "slack": slack,
        }
        if self.fault_schedule.faults:
            info["faults"] = self.fault_schedule.describe(self._time / self.parameters.orbit_rate)
            info["sensor_valid"] = self._sensor_valid.copy()
        info.update(self._plant_info())
        return info

    # ---- rendering ---------------------------------------------------------------------------
    def _record(self) -> None:
        if self.render_mode is None:
            return
        if self._renderer is None:
            self._renderer = TetherRenderer(self.render_mode, self.metadata["render_fps"])
        theta, _, lam, _ = self._state
        self._renderer.record(self._time, lam, theta, self._tension)

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode= to make")
            return None
        return self._renderer.draw(self._tether_points(), self.episode_time, self.u_max)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
