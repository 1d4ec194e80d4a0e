"""F-15-like fighter holding attitude and altitude through an in-flight fault."""

from collections.abc import Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tether_env.envs.episode_end import EPISODE_END
from tether_env.envs.f15_fault_kernels import REASONS, cost_and_envelope
from tether_env.envs.f15_render import F15Renderer
from tether_env.envs.validation import (
    ResetNeeded,
    check_reset_options,
    numeric_array,
    real_number,
)
from tether_env.faults import SENSOR_FAULTS, FaultSchedule
from tether_env.physics.f15 import (
    MEASUREMENT_NAMES,
    SURFACE_NAMES,
    F15Plant,
    euler_from_quaternion,
    quaternion_from_euler,
)
from tether_env.physics.f15_sensors import SENSOR_SUITES, sensor_layout, sensor_truth
from tether_env.sensors import SensorBank

__all__ = [
    "ACTION_WEIGHT",
    "END_CODE",
    "PHYSICS_DT",
    "TERMINATION_REASONS",
    "TRACKING_ERROR_SCALE",
    "TRACKING_ERROR_WEIGHT",
    "F15FaultEnv",
    "action_to_command",
    "command_to_action",
]

#: ``info["termination_reason"]`` by code: :data:`REASONS` of the losses of control ("" while
#: flying), then the task's end at ``episode_time`` (:data:`END_CODE`).
TERMINATION_REASONS = (*REASONS, EPISODE_END)
END_CODE = len(REASONS)

_DEG = np.pi / 180.0
PHYSICS_DT = 0.01
"""Step (s) of the RK4 steps the plant is integrated with, several per control period."""
DEFAULT_FAULTS = ({"kind": "locked", "target": "stabilator_left", "onset": (10.0, 20.0)},)
# The reward's normalised tracking errors (roll, pitch, altitude, airspeed, beta, p, q, r), their
# weights and the action weight: public, so that controllers can be designed on the same cost.
TRACKING_ERROR_SCALE = np.array(
    [10 * _DEG, 5 * _DEG, 100.0, 50.0, 5 * _DEG, 30 * _DEG, 10 * _DEG, 10 * _DEG]
)
TRACKING_ERROR_WEIGHT = np.array([1.0, 1.0, 1.0, 0.25, 0.5, 0.1, 0.1, 0.1])
ACTION_WEIGHT = 0.01
_STATE_BOUND = np.array(
    [1e8, 1e8, 1e6, 5e3, 5e3, 5e3, 1, 1, 1, 1, 50, 50, 50, 1, 1, 1, 1, 1, 1], dtype=float
)
_PRIVILEGED = ("state", "fault", "fault_parameters")
_SENSOR_BOUND = {
    "airspeed": (0.0, 5e3),
    "alpha": (-np.pi, np.pi),
    "beta": (-np.pi, np.pi),
    "body_rates": (-50.0, 50.0),
    "attitude": (-np.pi, np.pi),
    "altitude": (-1e5, 1e6),
    "specific_force": (-1e4, 1e4),
}


_ACTION_OF_CONTROL = np.array([0, 0, 1, 2, 3])  # the action driving each of the 5 controls


def _surface_scales(plant):
    """Deflection per unit action below and above zero for stabilator, aileron, rudder."""
    low = -plant.surface_min[[0, 2, 3]]
    high = plant.surface_max[[0, 2, 3]]
    return low, high


def action_to_command(action, plant: F15Plant):
    """Map normalised actions (..., 4) to the plant's physical control (..., 5).

    Stabilator, aileron and rudder map linearly on each side of zero onto their travel
    (so action 0 is zero deflection and ±1 the limits; the stabilator's -1..+1 is -26°..+15°);
    the throttle maps -1..1 onto 0..1. The stabilator command drives both halves.
    """
    return _to_command(np.asarray(action, dtype=float), _command_scales(plant))


def _command_scales(plant):
    """Deflection per unit action below and above zero of each of the 5 controls (the
    throttle's unused), the stabilator's twice: the scales :func:`_to_command` takes."""
    low, high = _surface_scales(plant)
    return low[[0, 0, 1, 2, 0]], high[[0, 0, 1, 2, 0]]


def _to_command(a, scales):
    """:func:`action_to_command` of float actions with the scales of :func:`_command_scales`."""
    low, high = scales
    spread = a[..., _ACTION_OF_CONTROL]
    command = np.where(spread < 0, spread * low, spread * high)
    command[..., 4] = 0.5 * (a[..., 3] + 1.0)
    return command


def command_to_action(command, plant: F15Plant):
    """Inverse of :func:`action_to_command` (the stabilator action is the mean of both halves)."""
    c = np.asarray(command, dtype=float)
    low, high = _surface_scales(plant)
    surfaces = np.stack([0.5 * (c[..., 0] + c[..., 1]), c[..., 2], c[..., 3]], axis=-1)
    scaled = np.where(surfaces < 0, surfaces / low, surfaces / high)
    return np.concatenate([scaled, 2.0 * c[..., 4:5] - 1.0], axis=-1)


def _fault_schedule(faults, layout, surface_limits):
    """The faults of one episode, validated: surfaces by name, positions (radians) inside each
    surface's travel."""
    return FaultSchedule(
        faults, actuators=SURFACE_NAMES, sensors=layout, actuator_limits=surface_limits, unit="rad"
    )


def _schedule_value(schedule, t, default):
    """Piecewise-constant command: the value (deg) of the last breakpoint at or before t."""
    value = default
    for time, degrees in schedule:
        if t + 1e-12 >= time:
            value = degrees * _DEG
    return value


class _Episode:
    """Everything of one episode that is not the plant state: streams, faults, sensors."""

    def __init__(self, config, faults, bank, index):
        self.config = config
        self.bank, self.index = bank, index
        self.layout = sensor_layout(bank.sensors)
        self.schedule = _fault_schedule(faults, self.layout, config["surface_limits"])
        self._next_event = self._next_change = 0.0
        self.corrupts_sensors = any(f.kind in SENSOR_FAULTS for f in self.schedule.faults)

    def reset(self, np_random, trim):
        """Draw the streams from the env's generator; return the initial state."""
        root = np.random.SeedSequence(int(np_random.integers(0, 2**63 - 1)))
        init_ss, sensor_ss, fault_ss = root.spawn(3)
        self.bank.reset(self.index, sensor_ss)
        self.schedule.reset(fault_ss)
        rng = np.random.default_rng(init_ss)
        x = trim.x.copy()
        if self.config["perturb"]:
            roll, pitch, yaw = euler_from_quaternion(x[6:10])
            d_roll, d_pitch = rng.uniform(-1.0, 1.0, 2) * np.array([2.0, 0.5]) * _DEG
            x[6:10] = quaternion_from_euler(roll[0] + d_roll, pitch[0] + d_pitch, yaw[0])
            x[3:6] += rng.uniform(-5.0, 5.0) * x[3:6] / np.linalg.norm(x[3:6])
            x[10:13] += rng.uniform(-0.5, 0.5, 3) * _DEG
        self.update_faults(0.0, x)
        return x

    def update_faults(self, t, x):
        """Fault state at time t, in effect from t on: sets ``fault_state`` and the plant's p,
        and the faults' description for ``info``.

        Both only change at an onset or a clearance, so they are recomputed only then: the
        state from the first time t with ``t >= event - 1e-12``, the description (whose
        activity is ``onset <= t + 1e-12 < end``) from the first with ``t + 1e-12 >= event``.
        """
        if t == 0.0 or t >= self._next_event - 1e-12:
            fs = self.fault_state = self.schedule.state(t, x[15:19])
            self.p = np.concatenate([fs.k, fs.b, fs.wing_damage])
            self._next_event = self.schedule.next_event(t)
            self._surfaces = (
                dict(zip(SURFACE_NAMES, fs.k.tolist(), strict=True)),
                dict(zip(SURFACE_NAMES, fs.b.tolist(), strict=True)),
            )
        if t == 0.0 or t + 1e-12 >= self._next_change:
            self._described = self.schedule.describe(t)
            self._next_change = self.schedule.next_event(t)

    def faults_info(self) -> dict:
        """``info["fault"]``, new containers each call (an info is the caller's to keep)."""
        k, b = self._surfaces
        return {
            "k": k.copy(),
            "b": b.copy(),
            "wing_damage": self.fault_state.wing_damage,
            "faults": tuple([d.copy() for d in self._described]),
        }

    def info(self, x, t, command, termination_reason, step_cost):
        """The step's ``info`` (see :class:`F15FaultEnv`), sensor flags from the last
        observation."""
        return {
            "time": t,
            "state": x.copy(),
            "privileged": _PRIVILEGED,
            "fault_parameters": self.p.copy(),
            "fault": self.faults_info(),
            "command": command,
            "sensor_fresh": self.fresh.copy(),
            "sensor_valid": self.valid.copy(),
            "termination_reason": termination_reason or None,
            "step_cost": step_cost,
        }


def _cost(y, x, action, command, action_trim):
    """Per-step quadratic tracking cost of every row (see the class docstring)."""
    errors = np.stack(
        [
            y[:, 6] - command[:, 0],
            y[:, 7] - command[:, 1],
            x[:, 2] - command[:, 2],
            y[:, 0] - command[:, 3],
            y[:, 2],
            x[:, 10],
            x[:, 11],
            x[:, 12],
        ],
        axis=1,
    )
    # A row-wise sum, not a BLAS product, so that a batch of rows equals single rows bitwise.
    tracking = np.sum((errors / TRACKING_ERROR_SCALE) ** 2 * TRACKING_ERROR_WEIGHT, axis=1)
    return tracking + ACTION_WEIGHT * np.sum((action - action_trim) ** 2, axis=1)


def _envelope_exceeded(y, x, altitude_floor):
    """Reason for loss of control per row ('' when inside the envelope)."""
    reasons = np.full(len(x), "", dtype=object)
    checks = (
        (~np.all(np.isfinite(x), axis=1), "non-finite state"),
        (np.abs(y[:, 6]) > 75 * _DEG, "bank beyond 75 deg"),
        (np.abs(y[:, 7]) > 45 * _DEG, "pitch beyond 45 deg"),
        ((y[:, 1] < -10 * _DEG) | (y[:, 1] > 30 * _DEG), "alpha outside [-10, 30] deg"),
        (x[:, 2] < altitude_floor, "altitude loss beyond 2,000 ft"),
    )
    for mask, reason in reversed(checks):
        reasons[mask] = reason
    return reasons


class F15FaultEnv(gym.Env):
    """
    ## Description

    An F-15-like fighter (6-DOF, JSBSim's public F-15 aerodynamics, two engines, four rate- and
    position-limited actuators; :mod:`tether_env.physics.f15`) flies wings level at 20,000 ft
    and 780 ft/s. During the episode a fault occurs: by default the left stabilator locks where
    it is at a time drawn uniformly in [10, 20] s (NASA flew an F-15 with one stabilator locked
    in 1990). The task is to hold the commanded attitude and altitude through it.

    ## Action Space

    ``Box(-1, 1, (4,), float32)``: stabilator (symmetric), aileron, rudder, throttle.
    Surfaces map linearly on each side of zero onto their travel (stabilator -26°..+15°,
    aileron ±20°, rudder ±30°); throttle -1..1 maps to idle..military. See
    :func:`action_to_command` and :func:`command_to_action`. Non-finite actions raise ValueError.

    ## Observation Space

    By default the sensor measurements (``Box(…, (13,), float64)``: true airspeed ft/s, α, β,
    body rates p, q, r, roll, pitch, heading (rad), altitude ft, body specific force ft/s²;
    :mod:`tether_env.physics.f15_sensors` gives the noise); ``sensors="degraded"`` gives 8
    channels at 10 Hz (no vanes, no accelerometers); a sequence of
    :class:`tether_env.sensors.Sensor` with those names gives a custom suite.
    ``observation="state"`` gives the true
    19-component plant state (:data:`tether_env.physics.f15.STATE_NAMES`). Values are clipped to
    the (wide, finite) bounds of the space.

    ## Rewards

    ``-cost`` per step, with cost = Σ wᵢ (eᵢ/sᵢ)² + 0.01 |a - a_trim|² over the errors in roll,
    pitch, altitude, airspeed, sideslip, p, q, r (scales 10°, 5°, 100 ft, 50 ft/s, 5°, 30°/s,
    10°/s, 10°/s; weights 1, 1, 1, 0.25, 0.5, 0.1, 0.1, 0.1) and a_trim the trim action. A loss of
    control costs ``crash_penalty`` once plus the cost of its step for every step left in the
    episode (as if the aircraft stayed where it was lost). A policy gains by ending the episode
    only if it would fly on at a higher cost than that step's: angle of attack is not in the
    cost, so leaving the envelope through it can be cheap for a policy that flies badly.

    ## Starting State

    The trim point (:meth:`F15Plant.trim`), perturbed from the episode's initial-state stream:
    roll ±2°, pitch ±0.5°, airspeed ±5 ft/s, body rates ±0.5°/s (uniform); ``perturb=False``
    starts exactly trimmed.

    ## Episode End

    Terminated at ``episode_time`` (60 s, 3,000 steps of 50 Hz) with
    ``info["termination_reason"] == "episode_end"``: the task's end, as on the tether
    (:mod:`tether_env.envs.episode_end`). Terminated earlier on loss of control: |bank| > 75°,
    |pitch| > 45°, α outside [-10°, 30°], altitude more than 2,000 ft below the start, or a
    non-finite state. Never truncated.

    ## Arguments

    ``altitude_ft`` (20,000), ``airspeed_fps`` (780), ``faults`` (list of
    :class:`tether_env.faults.Fault` or dicts; default the locked left stabilator; also
    ``reset(options={"faults": [...]})``), ``fault_choices`` (instead of ``faults``: several
    such lists, each episode's drawn uniformly from ``np_random`` at reset, e.g. to train one
    policy for every fault), ``observation`` ("measurement" | "state"), ``sensors``
    ("full" | "degraded"), ``pitch_command`` / ``roll_command`` (sequences of (time s, deg)
    breakpoints, piecewise constant; default the trim pitch and wings level), ``episode_time``,
    ``perturb``, ``crash_penalty`` (100), ``render_mode`` ("rgb_array" | "human").

    Fault positions (``locked``, ``hard_over``) are deflections in radians and must lie inside
    the surface's travel (stabilator -26°..+15°, aileron ±20°, rudder ±30°);
    ``partial_loss`` / ``loss_of_effectiveness`` take a value in [0, 1] (see
    :class:`tether_env.faults.Fault`).

    ``info`` holds, flagged in ``info["privileged"]``, the true state and the true fault
    (``fault``: ``k``, ``b`` of each surface, wing damage, each fault's onset and activity,
    reported from the first observation at or after the onset, the plant feeling the fault from
    that time on; ``fault_parameters``: the same as the plant's parameter vector, k and b of the
    four surfaces then wing damage), plus ``time`` (s), ``command``, sensor freshness/validity,
    ``step_cost`` (the step's tracking cost, the crash cost of a loss of control left out: 0 at
    reset) and ``termination_reason`` (None while flying, ``"episode_end"`` at the end, or why
    control was lost), the keys the tether
    environments also report. The fault state is updated at each 50 Hz step; physics is RK4 at
    100 Hz (``physics_substeps`` steps of :data:`PHYSICS_DT` per step).

    ## Errors and fallbacks

    Invalid configuration raises at construction, naming the argument: ``episode_time`` must
    be at least one step (0.02 s), a fault out of range (above) or on an unknown surface
    raises ValueError instead of being clamped. An action that is not numeric raises
    TypeError, one that does not have 4 entries or is not finite ValueError. An unknown
    ``reset`` option (only ``faults`` exists) raises ValueError listing the valid ones.
    ``step`` before ``reset`` or after the episode ended raises :class:`ResetNeeded`
    (a RuntimeError).

    ## Version History

    * v0: Initial version; ``observation="measurement"`` (was ``"sensors"``),
      ``info["time"]``, ``info["termination_reason"]`` and ``info["step_cost"]`` (were
      ``info["t"]`` and ``info["termination"]``, ``""`` while running) name what both plant
      families share; ``info["fault_parameters"]`` added; the end at ``episode_time`` is a
      termination (``"episode_end"``; it was a truncation), as on the tether;
      ``fault_choices`` added (the default episodes are unchanged).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 25}

    def __init__(
        self,
        altitude_ft: float = 20_000.0,
        airspeed_fps: float = 780.0,
        faults: Sequence | None = None,
        fault_choices: Sequence[Sequence] | None = None,
        observation: str = "measurement",
        sensors: str | Sequence = "full",
        pitch_command: Sequence = (),
        roll_command: Sequence = (),
        episode_time: float = 60.0,
        perturb: bool = True,
        crash_penalty: float = 100.0,
        render_mode: str | None = None,
        plant: F15Plant | None = None,
    ):
        if observation not in ("measurement", "state"):
            raise ValueError(f"observation must be 'measurement' or 'state', got {observation!r}")
        if isinstance(sensors, str):
            if sensors not in SENSOR_SUITES:
                raise ValueError(f"sensors must be one of {tuple(SENSOR_SUITES)}, got {sensors!r}")
            sensors = SENSOR_SUITES[sensors]
        suite = tuple(sensors)
        unknown = {s.name for s in suite} - set(_SENSOR_BOUND)
        if unknown:
            raise ValueError(f"unknown sensors {sorted(unknown)}; known: {sorted(_SENSOR_BOUND)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.plant = plant if plant is not None else F15Plant()
        self.trim = self.plant.trim(altitude_ft, airspeed_fps)
        if not self.trim.success:
            raise RuntimeError(
                f"no trim at {altitude_ft} ft, {airspeed_fps} ft/s: {self.trim.message}"
            )
        self.dt = 0.02
        # What a model must take to integrate this plant exactly (the filters' substeps).
        self.physics_substeps = round(self.dt / PHYSICS_DT)
        episode_time = real_number(episode_time, "episode_time", low=self.dt)
        crash_penalty = real_number(crash_penalty, "crash_penalty", low=0.0)
        self.n_steps = round(episode_time / self.dt)  # steps per episode
        surface_limits = {
            name: (float(low), float(high))
            for name, low, high in zip(
                SURFACE_NAMES, self.plant.surface_min, self.plant.surface_max, strict=True
            )
        }
        if fault_choices is None:
            choices = [DEFAULT_FAULTS if faults is None else faults]
        elif faults is not None:
            raise ValueError("give faults or fault_choices, not both")
        elif isinstance(fault_choices, str | dict) or not isinstance(fault_choices, Sequence):
            raise TypeError(
                f"fault_choices must be a sequence of fault lists, got {fault_choices!r}"
            )
        elif len(fault_choices) == 0:
            raise ValueError("fault_choices is empty: give at least one list of faults")
        else:
            choices = fault_choices
        # Each episode's faults are one of these (one entry: always the same ones).
        self.fault_choices = tuple(
            self._checked_faults(choice, suite, surface_limits) for choice in choices
        )
        low = np.concatenate([np.full(s.size, _SENSOR_BOUND[s.name][0]) for s in suite])
        high = np.concatenate([np.full(s.size, _SENSOR_BOUND[s.name][1]) for s in suite])
        self.config = {
            "observation": observation,
            "sensors": suite,
            "perturb": perturb,
            "obs_bounds": (low, high),
            "pitch_command": tuple(pitch_command),
            "roll_command": tuple(roll_command),
            "episode_time": float(episode_time),
            "crash_penalty": float(crash_penalty),
            "altitude_ft": float(altitude_ft),
            "airspeed_fps": float(airspeed_fps),
            "surface_limits": surface_limits,
        }
        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        if observation == "state":
            self.observation_space = spaces.Box(-_STATE_BOUND, _STATE_BOUND, dtype=np.float64)
        else:
            self.observation_space = spaces.Box(low, high, dtype=np.float64)
        self.action_trim = command_to_action(self.trim.u, self.plant)
        roll0, pitch0, _ = euler_from_quaternion(self.trim.x[6:10])
        self._trim_attitude = (float(roll0[0]), float(pitch0[0]))
        self._bank, self._bank_index = SensorBank(suite, 1), 0
        self._step_constants = _StepConstants(self)
        self._episode = None
        self._renderer = None
        self.x = None
        self._episode_over = False

    @staticmethod
    def _checked_faults(faults, suite, surface_limits) -> tuple:
        """The faults as given, after checking them once against the surfaces and sensors."""
        if isinstance(faults, str | dict) or not isinstance(faults, Sequence):
            raise TypeError(f"faults must be a sequence of Fault or dict, got {faults!r}")
        _fault_schedule(faults, sensor_layout(suite), surface_limits)
        return tuple(faults)

    # ------------------------------------------------------------------ shared with the vector env
    def _command(self, t):
        """Roll, pitch, altitude and airspeed commanded at time t."""
        c = self.config
        roll0, pitch0 = self._trim_attitude
        return np.array(
            [
                _schedule_value(c["roll_command"], t, roll0),
                _schedule_value(c["pitch_command"], t, pitch0),
                c["altitude_ft"],
                c["airspeed_fps"],
            ]
        )

    def _begin(self, options):
        options = check_reset_options(options, ("faults",))
        faults = self.fault_choices[0]
        if len(self.fault_choices) > 1:  # one choice draws nothing: its episodes stay as they were
            faults = self.fault_choices[int(self.np_random.integers(len(self.fault_choices)))]
        if "faults" in options:
            faults = self._checked_faults(
                options["faults"], self.config["sensors"], self.config["surface_limits"]
            )
        self._episode = _Episode(self.config, faults, self._bank, self._bank_index)
        x = self._episode.reset(self.np_random, self.trim)
        self.t = 0.0
        self.steps = 0
        self._episode_over = False
        return x

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.x, y = self._start(self._begin(options))
        obs, fresh, valid = _observe([self], self.x[None], y[None])
        obs = obs[0]
        self._episode.fresh, self._episode.valid = fresh[0], valid[0]
        self._history = [(self.t, self.x.copy())]
        info = self._episode.info(self.x, self.t, self._command(self.t), None, 0.0)
        return obs, info

    def step(self, action):
        if self.x is None:
            raise ResetNeeded("call reset() before step()")
        if self._episode_over:
            raise ResetNeeded(
                "the episode has ended (terminated or truncated); call reset() before step()"
            )
        action = _checked_actions(action, (4,))
        action = np.clip(action, -1.0, 1.0)
        u = _to_command(action, self._step_constants.command_scales)
        episode = self._episode
        x, y = self._advance(u, episode.p)
        self.x = x
        self.steps += 1
        self.t = self.steps * self.dt
        obs, reward, terminated, truncated, parts = _finish([self], x[None], y[None], action[None])
        commands, reasons, step_cost, fresh, valid = parts
        episode.fresh, episode.valid = fresh[0], valid[0]
        info = episode.info(x, self.t, commands[0], reasons[0], float(step_cost[0]))
        terminated, truncated = bool(terminated[0]), bool(truncated[0])
        self._episode_over = terminated or truncated
        if self.render_mode is not None:
            self._history.append((self.t, x.copy()))
        if self.render_mode == "human":
            self.render()
        return obs[0], float(reward[0]), terminated, truncated, info

    # ------------------------------------------------------------------ the truth plant
    # Hooks that a subclass overrides to fly another truth (JSBSim's f15:
    # :class:`tether_env.envs.f15_jsbsim.JSBSimF15FaultEnv`); the vector env integrates
    # :attr:`plant` itself.
    def _start(self, x):
        """Truth state (19,) and measurement truth (13,) at reset, from the drawn state x."""
        return x, self.plant.h(x, self.trim.u)

    def _advance(self, u, p):
        """Truth state and measurement truth one control period after :attr:`x`, with the
        physical control u held and the fault parameters p."""
        return self.plant.advance(self.x, u, p, PHYSICS_DT, self.physics_substeps)

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode")
            return None
        if self._renderer is None:
            self._renderer = F15Renderer(self.render_mode)
        return self._renderer.draw(self._history, self._command(self.t))

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class _StepConstants:
    """What every step of one environment configuration reads, gathered once."""

    def __init__(self, env: F15FaultEnv):
        config = env.config
        self.command_scales = _command_scales(env.plant)
        roll0, pitch0 = env._trim_attitude
        self.fixed_command = None
        if not config["roll_command"] and not config["pitch_command"]:
            self.fixed_command = np.array(
                [roll0, pitch0, config["altitude_ft"], config["airspeed_fps"]]
            )
        self.kernel_constants = np.concatenate(
            [
                TRACKING_ERROR_SCALE,
                TRACKING_ERROR_WEIGHT,
                env.action_trim,
                [ACTION_WEIGHT, 75 * _DEG, 45 * _DEG, -10 * _DEG, 30 * _DEG],
                [config["altitude_ft"] - 2000.0],
            ]
        )
        columns = sensor_truth(np.arange(len(MEASUREMENT_NAMES)))
        self.truth_columns = np.concatenate(
            [np.atleast_1d(columns[sensor.name]) for sensor in config["sensors"]]
        )
        self.state_observation = config["observation"] == "state"
        self.obs_bounds = (
            (-_STATE_BOUND, _STATE_BOUND) if self.state_observation else config["obs_bounds"]
        )


def _checked_actions(actions, shape: tuple) -> np.ndarray:
    """Actions as a float array of ``shape`` (normalised, not clipped); TypeError when not
    numeric, ValueError on a wrong shape (a single env also takes a (1, 4) batch) or a
    non-finite entry."""
    if type(actions) is np.ndarray and actions.shape == shape and actions.dtype.kind == "f":
        a = actions.astype(float)  # the common case, with numeric_array's result
    else:
        a = numeric_array(actions, "action")
        if a.shape != shape and not (a.size == 4 and len(shape) == 1 and a.shape == (1, 4)):
            raise ValueError(
                f"action must have shape {shape} (stabilator, aileron, rudder, throttle"
                f"{' per sub-environment' if len(shape) == 2 else ''}), got shape {a.shape}"
            )
        a = a.reshape(shape)
    if not np.isfinite(a).all():
        raise ValueError(f"action must be finite, got {a}")
    return a


def _commands(env, times):
    """Command rows (roll, pitch, altitude, airspeed) at ``times`` (one per row) of environments
    of ``env``'s configuration: :meth:`F15FaultEnv._command` of each."""
    fixed = env._step_constants.fixed_command
    if fixed is not None:
        return np.repeat(fixed[None], len(times), axis=0)
    config = env.config
    roll0, pitch0 = env._trim_attitude
    commands = np.empty((len(times), 4))
    for column, schedule, default in (
        (0, config["roll_command"], roll0),
        (1, config["pitch_command"], pitch0),
    ):
        value = np.full(len(times), default)
        for time, degrees in schedule:
            value = np.where(times + 1e-12 >= time, degrees * _DEG, value)
        commands[:, column] = value
    commands[:, 2], commands[:, 3] = config["altitude_ft"], config["airspeed_fps"]
    return commands


def _judge(env, x, y, actions, times):
    """Commands, step costs, rewards, terminations, truncations (none) and termination codes
    (into :data:`TERMINATION_REASONS`) of rows of ``env``'s configuration whose plants just
    moved to the rows of x (measurement truths y) under the clipped ``actions``, at ``times``
    (s, one per row)."""
    config = env.config
    commands = _commands(env, times)
    step_cost = np.empty(len(times))
    codes = np.empty(len(times), dtype=np.int64)
    constants = env._step_constants.kernel_constants
    cost_and_envelope(x, y, actions, commands, constants, step_cost, codes)
    lost = codes != 0
    # A loss of control also costs this step's cost for every step left, as if the aircraft
    # stayed where it was lost: otherwise ending the episode early would be cheaper than flying
    # on with large errors, and an agent would learn to crash.
    steps_left = np.round((config["episode_time"] - times) / env.dt)
    cost = step_cost + lost * (config["crash_penalty"] + steps_left * step_cost)
    # The task's end is a terminal state, as on the tether (tether_env.envs.episode_end).
    codes = np.where(~lost & (times >= config["episode_time"] - 1e-9), END_CODE, codes)
    terminated = codes != 0
    return commands, step_cost, -cost, terminated, np.zeros_like(terminated), codes


def _finish(envs, x, y, actions):
    """Observations, rewards, terminations, truncations and the parts of the infos
    (commands, termination reasons, step costs, sensor freshness and validity) of
    environments of one configuration whose plants just moved to the rows of x, with
    measurement truths y; fault states updated to the environments' times."""
    times = np.array([env.t for env in envs])
    commands, step_cost, rewards, terminated, truncated, codes = _judge(
        envs[0], x, y, actions, times
    )
    for k, env in enumerate(envs):
        episode, t = env._episode, env.t
        if t >= episode._next_event - 1e-12 or t + 1e-12 >= episode._next_change:
            episode.update_faults(t, x[k])
    observations, fresh, valid = _observe(envs, x, y, times)
    reasons = [TERMINATION_REASONS[code] for code in codes.tolist()]
    parts = (commands, reasons, step_cost, fresh, valid)
    return observations, rewards, terminated, truncated, parts


def _observe(envs, x, y, times=None):
    """Observations, sensor freshness and validity of environments sharing one sensor bank,
    after their plants moved to x."""
    if times is None:
        times = np.array([env.t for env in envs])
    rows = np.array([env._bank_index for env in envs])
    corrupting = [(k, env._episode) for k, env in enumerate(envs) if env._episode.corrupts_sensors]
    return _observe_rows(envs[0], x, y, times, rows, corrupting)


def _observe_rows(env, x, y, times, rows, corrupting):
    """Observations, sensor freshness and validity of environments of ``env``'s configuration
    and sensor bank whose plants moved to the rows of x (measurement truths y).

    Parameters
    ----------
    env : F15FaultEnv
        Any of the environments (their configuration and bank are shared).
    x, y : ndarray, shapes (K, 19), (K, 13)
    times : ndarray, shape (K,)
        Each row's time (s).
    rows : ndarray of int, shape (K,)
        Each row's row of the sensor bank.
    corrupting : sequence of (int, _Episode)
        The rows (indices into x) whose episode has sensor faults, with that episode.
    """
    constants = env._step_constants
    measured = env._bank.measure_rows(y[:, constants.truth_columns], times, rows)
    fresh = env._bank.fresh[rows]
    valid = np.ones(fresh.shape, dtype=bool)
    for k, episode in corrupting:
        measured[k], fresh[k], valid[k] = episode.schedule.corrupt(
            measured[k], fresh[k], float(times[k])
        )
    low, high = constants.obs_bounds
    return np.clip(x if constants.state_observation else measured, low, high), fresh, valid
