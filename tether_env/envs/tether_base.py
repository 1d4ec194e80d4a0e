"""Gymnasium plumbing shared by the tether retrieval environments (rigid and flexible plants).

:class:`RetrievalTask` is the task both the single and the batched environments pose: the
paper's retrieval objective, the action <-> tension map, the episode timing and the termination
tests, all vectorised. :class:`TetherRetrievalEnv` is the single-plant ``gym.Env`` built on it;
a plant subclass supplies only the physics hooks (``_reset_plant``, ``_advance``,
``_plant_info``, ``_tether_points``). :class:`TetherRenderer` draws the tether's shape in the
orbital frame beside the histories of Lambda, theta and tension (matplotlib, headless-safe).
"""

import math
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tether_env.envs.validation import (
    ResetNeeded,
    check_reset_options,
    matrix,
    numeric_array,
    real_number,
    state_std,
    state_vector,
)
from tether_env.faults import FaultSchedule
from tether_env.physics.tether_units import TetherParameters
from tether_env.sensors import Sensor, SensorSuite

__all__ = [
    "DEFAULT_U_MAX",
    "TERMINATION_REASONS",
    "RetrievalTask",
    "TetherRenderer",
    "TetherRetrievalEnv",
    "default_sensors",
]

MAX_EPISODE_STEPS = 10**9
"""Most steps an episode may have: beyond, ``control_dt`` is a mistake (e.g. a denormal)."""
DEFAULT_U_MAX = 8.0
"""Largest commandable nondimensional tension (102 N at the defaults): the hold tension at
20 km is ~3.06 and the feedback-linearised baseline law peaks at 5.85 on the
nominal retrieval, so 8 leaves margin."""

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

TERMINATION_REASONS = (None, "diverged", "reeled_in", "tumbling", "overdeployed")
"""``info["termination_reason"]`` values, indexed by :meth:`RetrievalTask.failure_codes`."""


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
        Extra cost charged at a termination (the terminal cost is charged too); a diverged
        state is charged only this, since its cost is not finite.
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
        terminated = code != 0
        truncated = not terminated and self._step_count >= self.n_steps
        self._episode_over = terminated or truncated
        if code == 1:
            step_cost, cost = math.nan, self.termination_penalty
        else:
            step_cost = state_cost + self.control_cost_rate(u) * dt
            if terminated or truncated:
                step_cost += float(self.terminal_cost(self._state))
            cost = step_cost + self.termination_penalty if terminated else step_cost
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


class TetherRenderer:
    """Matplotlib drawing of a tether episode: shape in the orbital frame and histories.

    ``"rgb_array"`` renders off-screen (Agg canvas, no display needed); ``"human"`` shows a
    pyplot window when the backend is interactive and otherwise only draws.
    """

    def __init__(self, render_mode: str, fps: float):
        self.render_mode = render_mode
        self.fps = fps
        self.figure = None
        self.clear()

    def clear(self) -> None:
        self.history: list[tuple[float, float, float, float]] = []

    def record(self, t: float, lam: float, theta: float, u: float) -> None:
        self.history.append((t, lam, theta, u))

    def _setup(self):
        if self.render_mode == "human":
            import matplotlib.pyplot as plt

            plt.ion()
            self.figure = plt.figure(figsize=(8, 4))
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self.figure = Figure(figsize=(8, 4), dpi=80)
            FigureCanvasAgg(self.figure)
        grid = self.figure.add_gridspec(3, 2, width_ratios=(1, 1.4))
        self.ax_shape = self.figure.add_subplot(grid[:, 0])
        self.ax_hist = [self.figure.add_subplot(grid[i, 1]) for i in range(3)]

    def draw(self, points: np.ndarray, t_end: float, u_max: float):
        if self.figure is None:
            self._setup()
        hist = np.array(self.history, dtype=float).reshape(-1, 4)
        ax = self.ax_shape
        ax.clear()
        # along-track to the right, radial up, as seen looking along the orbit normal
        ax.plot(points[:, 1], points[:, 0], "-o", ms=2, color="tab:blue")
        ax.plot(points[-1, 1], points[-1, 0], "s", color="tab:red")
        ax.plot(0.0, 0.0, "k^")
        ax.set_xlim(-0.8, 0.8)
        ax.set_ylim(-0.1, 1.1)
        ax.set_aspect("equal")
        ax.set_xlabel("along track y / L")
        ax.set_ylabel("radial x / L")
        labels = ("Lambda", "theta [deg]", "u")
        columns = (hist[:, 1], np.degrees(hist[:, 2]), hist[:, 3])
        limits = ((0.0, 1.1), (-90.0, 90.0), (0.0, u_max))
        for axis, label, column, lim in zip(self.ax_hist, labels, columns, limits, strict=True):
            axis.clear()
            axis.plot(hist[:, 0], column, color="tab:blue")
            axis.set_xlim(0.0, t_end)
            axis.set_ylim(*lim)
            axis.set_ylabel(label, fontsize=8)
            axis.tick_params(labelsize=7)
        self.ax_hist[-1].set_xlabel("tau")
        self.figure.tight_layout()
        self.figure.canvas.draw()
        if self.render_mode == "human":
            import matplotlib
            import matplotlib.pyplot as plt

            if matplotlib.get_backend().lower() != "agg":
                plt.pause(1.0 / self.fps)
            return None
        return np.asarray(self.figure.canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        if self.figure is not None and self.render_mode == "human":
            import matplotlib.pyplot as plt

            plt.close(self.figure)
        self.figure = None
