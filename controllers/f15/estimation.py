"""Joint state and fault estimation on the F-15-like plant: the filter models.

The filters estimate a 16-component flight state in Euler-angle coordinates (north and east are
dropped: nothing depends on them) together with the effective-deflection gain ``k`` and offset
``b`` of both stabilator halves, which follow random walks in an augmented state
(:func:`controllers.filters.augment_with_parameters`). The prior model propagates with one RK4
step of :class:`~tether_env.physics.f15.F15Plant` over the 0.02 s control period (the truth
takes two of 0.01 s; ``substeps=2`` does the same) and measures with the plant's own
measurement function, restricted to the channels of a sensor suite.

Euler angles rather than the quaternion: sigma points and EKF perturbations of a quaternion leave
the unit sphere, and its covariance is singular along the norm. The conversions below are
analytic (complex-step safe) inside the flight envelope (|bank| < 180°, |pitch| < 90°,
|heading| < 180°).

The flights and the figures of merit of the estimation benchmark are in
:mod:`controllers.f15.flights`.
"""

from collections.abc import Sequence
from typing import Any

import numpy as np

from controllers.filters import (
    ExtendedKalmanFilter,
    KalmanFilterBase,
    SquareRootUKF,
    UnscentedKalmanFilter,
    augment_with_parameters,
)
from controllers.filters.adaptive import InnovationTriggeredNoise
from tether_env.envs.f15_fault import action_to_command
from tether_env.physics.f15 import (
    PARAMETER_NAMES,
    F15Plant,
    euler_from_quaternion_analytic,
    quaternion_from_euler,
)
from tether_env.physics.f15_sensors import sensor_truth

__all__ = [
    "ALARM_FALSE_ALARM",
    "ALARM_WINDOW",
    "DEFAULT_PROCESS_STD",
    "FAULT_JUMP_STD",
    "ESTIMATED_PARAMETERS",
    "PROCESS_NOISE_GROUPS",
    "N_AUGMENTED",
    "N_FILTER_STATE",
    "PARAMETER_INDEX",
    "FILTER_KINDS",
    "FILTER_STATE_NAMES",
    "F15EstimationModel",
    "to_filter_state",
    "to_plant_state",
]

_DEG = np.pi / 180.0
FILTER_STATE_NAMES = (
    "altitude_ft", "u_fps", "v_fps", "w_fps", "roll_rad", "pitch_rad", "yaw_rad",
    "p_rad_s", "q_rad_s", "r_rad_s", "power_left", "power_right",
    "stabilator_left_rad", "stabilator_right_rad", "aileron_rad", "rudder_rad",
)  # fmt: skip
ESTIMATED_PARAMETERS = (
    "k_stabilator_left",
    "k_stabilator_right",
    "b_stabilator_left",
    "b_stabilator_right",
)
PARAMETER_INDEX = np.array([PARAMETER_NAMES.index(n) for n in ESTIMATED_PARAMETERS])
N_FILTER_STATE = len(FILTER_STATE_NAMES)
N_AUGMENTED = N_FILTER_STATE + len(ESTIMATED_PARAMETERS)
FILTER_KINDS = ("srukf", "srukf_small_alpha", "ekf", "ukf")
# One standard deviation of the process noise per 0.02 s step. The prior model is the truth
# model up to the integration step, so the state noise is small; the fault parameters walk fast
# enough to follow a lock within about a second.
_STATE_NOISE = np.array(
    [2e-3, 1e-3, 1e-3, 1e-3, 1e-6, 1e-6, 1e-6, 5e-6, 5e-6, 5e-6, 1e-6, 1e-6,
     1e-4, 1e-4, 1e-6, 1e-6]
)  # fmt: skip
_PARAMETER_NOISE = np.array([0.02, 0.02, 0.2 * _DEG, 0.2 * _DEG])
DEFAULT_PROCESS_STD = np.concatenate([_STATE_NOISE, _PARAMETER_NOISE])
"""Process-noise standard deviation per step of each augmented state, before tuning."""
PROCESS_NOISE_GROUPS = {
    "translation": [0, 1, 2, 3],
    "rotation": [4, 5, 6, 7, 8, 9],
    "actuators": [10, 11, 12, 13, 14, 15],
    "k": [16, 17],
    "b": [18, 19],
}
"""Blocks of the augmented state that share one process-noise scale when it is tuned: altitude
and body velocity, attitude and rates, engines and surfaces, and the two fault parameters (few
scales, so that a tuning costs a few hundred filter runs)."""
# Prior of the initial state: the environment's perturbation of the trim, uniform, so the
# variance is half-range² / 3: roll ±2°, pitch ±0.5°, body rates ±0.5°/s, and airspeed ±5 ft/s
# along the trim velocity (a rank-one block of u, v, w: _AIRSPEED_HALF_RANGE). Where the start
# is exact (altitude, heading, velocity across its trim direction, engines, surfaces) a standard
# deviation far below what the sensors resolve keeps P0 positive definite: a wider one claims an
# uncertainty the start does not have, and the filter stays conservative in the directions the
# sensors resolve slowly (altitude, airspeed, heading) for the whole flight.
_AIRSPEED_HALF_RANGE = 5.0
_INITIAL_STD = np.array(
    [0.1, *(0.01,) * 3, 2.0 * _DEG / np.sqrt(3), 0.5 * _DEG / np.sqrt(3),
     0.001 * _DEG, *(0.5 * _DEG / np.sqrt(3),) * 3, 1e-3, 1e-3, *(0.01 * _DEG,) * 4]
)  # fmt: skip
_INITIAL_PARAMETER_STD = np.array([0.02, 0.02, 0.05 * _DEG, 0.05 * _DEG])
_START_PERTURBED = np.array([4, 5, 7, 8, 9])
"""Flight states the environment's start draws around the trim (roll, pitch, body rates; and
the airspeed, the rank-one velocity block): in every other direction it starts on the trim."""
FAULT_JUMP_STD = 10.0 * _INITIAL_PARAMETER_STD
"""Standard deviation of a fault's jump of k and b (0.2 and 0.5°) that a fault alarm opens the
parameters' covariance to (:meth:`F15EstimationModel.make_alarmed_filter`); the parameter
random walk of the alert regime covers jumps beyond it."""
ALARM_WINDOW = 10
"""Updates whose NIS the fault alarm sums (0.2 s with every sensor at 50 Hz, 1 s at 10 Hz)."""
ALARM_FALSE_ALARM = 1e-4
"""The alarm's false-alarm probability per update of a consistent filter."""


def _checked_std(value, name: str) -> np.ndarray:
    """``value`` as process-noise standard deviations of the augmented state (N_AUGMENTED,)."""
    std = np.asarray(value, dtype=float)
    if std.shape != (N_AUGMENTED,) or not np.all(np.isfinite(std)) or np.any(std < 0):
        raise ValueError(f"{name} must be {N_AUGMENTED} finite non-negative numbers, got {value!r}")
    return std


def to_filter_state(x):
    """Plant states (K, 19) to filter states (K, 16)."""
    x = np.atleast_2d(x)
    roll, pitch, yaw = euler_from_quaternion_analytic(x[:, 6:10])
    return np.column_stack([x[:, 2], x[:, 3:6], roll, pitch, yaw, x[:, 10:19]])


def to_plant_state(xf):
    """Filter states (K, 16) to plant states (K, 19) at north = east = 0."""
    xf = np.atleast_2d(xf)
    quat = quaternion_from_euler(xf[:, 4], xf[:, 5], xf[:, 6])
    zeros = np.zeros((xf.shape[0], 2), dtype=xf.dtype)
    return np.column_stack([zeros, xf[:, 0], xf[:, 1:4], quat, xf[:, 7:16]])


class F15EstimationModel:
    """Augmented flight-state and stabilator-fault model of the F-15 for the filters.

    Parameters
    ----------
    plant : F15Plant
        Prior model (the truth's own by default: the mismatch is the integration step).
    sensors : sequence of Sensor
        The suite the filter reads (its names select the measurement channels, its noise
        gives R).
    trim : TrimResult
        Trim of the flight condition: initial estimate and the control used in ``hx``.
    dt : float
        Filter step (the environment's control period).
    action_input : bool
        ``fx`` takes the environment's normalised action (as
        :class:`~controllers.in_the_loop.FilterInTheLoop` passes it) instead of the physical
        control.
    process_std : array_like, shape (20,), optional
        Process-noise standard deviation per 0.02 s step of each augmented state (Q is its
        square on the diagonal); default :data:`DEFAULT_PROCESS_STD`. Tuned values come from
        :func:`controllers.filters.tuning.tune_process_noise` on training flights.
    substeps : int
        RK4 steps per filter step: 1 (the default) predicts over ``dt`` in one step; 2 at
        ``dt = 0.02`` integrates as the environment's truth plant does (two steps of 0.01 s),
        so that on that plant the prior model is exact.

    Attributes
    ----------
    augmented : AugmentedModel
        ``fx(Z, u)``, ``hx(Z)`` on augmented states Z = [16 flight states, k_L, k_R, b_L, b_R],
        with Q, x0, P0.
    R : ndarray
        Measurement noise covariance of the suite.
    sensor_names : tuple of str
    """

    def __init__(
        self,
        plant: F15Plant,
        sensors: Sequence,
        trim,
        dt: float = 0.02,
        action_input=False,
        process_std: Sequence[float] | None = None,
        substeps: int = 1,
    ):
        std = (
            DEFAULT_PROCESS_STD if process_std is None else _checked_std(process_std, "process_std")
        )
        if isinstance(substeps, bool) or not isinstance(substeps, int | np.integer) or substeps < 1:
            raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
        self.plant, self.trim, self.dt = plant, trim, float(dt)
        self.substeps = int(substeps)
        self.action_input = action_input
        self.sensor_names = tuple(s.name for s in sensors)
        columns = sensor_truth(np.arange(13))
        self.channels = np.concatenate([np.atleast_1d(columns[name]) for name in self.sensor_names])
        self.sizes = [s.size for s in sensors]
        self.R = np.diag(
            np.concatenate([np.broadcast_to(s.noise_std, (s.size,)) for s in sensors]) ** 2
        )
        theta0 = plant.nominal_parameters[PARAMETER_INDEX]
        P0 = np.diag(_INITIAL_STD**2)
        direction = trim.x[3:6] / np.linalg.norm(trim.x[3:6])
        P0[1:4, 1:4] += _AIRSPEED_HALF_RANGE**2 / 3.0 * np.outer(direction, direction)
        self.augmented = augment_with_parameters(
            self._propagate,
            self._measure,
            np.diag(std[:N_FILTER_STATE] ** 2),
            to_filter_state(trim.x)[0],
            P0,
            theta0,
            np.diag(_INITIAL_PARAMETER_STD**2),
            Q_theta=np.diag(std[N_FILTER_STATE:] ** 2),
        )

    def _full_parameters(self, theta):
        p = np.broadcast_to(self.plant.nominal_parameters, theta.shape[:-1] + (10,))
        p = p.astype(theta.dtype)
        p[..., PARAMETER_INDEX] = theta
        return p

    def _propagate(self, X, u, theta):
        if self.action_input:
            u = action_to_command(np.clip(np.asarray(u, dtype=float), -1.0, 1.0), self.plant)
        x, p = to_plant_state(X), self._full_parameters(theta)
        for _ in range(self.substeps):
            x = self.plant.step(x, u, p, self.dt / self.substeps)
        return to_filter_state(x)

    def _measure(self, X, theta):
        x = to_plant_state(X)
        out = self.plant.outputs(x, self.trim.u)
        y = np.column_stack(
            [out["airspeed"], out["alpha"], out["beta"], X[:, 7:10], X[:, 4:7], X[:, 0],
             out["specific_force"]]
        )  # fmt: skip
        return y[:, self.channels]

    def draw_initial_estimate(self, rng: np.random.Generator) -> np.ndarray:
        """An initial estimate (N_AUGMENTED,) for a Monte Carlo consistency test: the prior's
        mean plus a draw from the part of P0 the environment's start leaves unperturbed.

        The start perturbs only :data:`_START_PERTURBED` and the airspeed. An estimate on the
        trim is therefore exact in the other directions of the 10 flight states a NEES counts
        (altitude, heading, the velocity across the trim's), whatever P0 says there: the
        expected NEES of the first step is 6, not 10, for any filter right about the rest.
        With this draw the initial error is distributed with covariance P0, as the test
        assumes."""
        P0 = self.augmented.P0
        variance = np.diag(P0).copy()
        variance[_START_PERTURBED] = 0.0
        # The velocity block is c² I plus the airspeed's rank-one term: c² is its least
        # eigenvalue (also for a prior scaled as a whole).
        variance[1:4] = np.linalg.eigvalsh(P0[1:4, 1:4])[0]
        return self.augmented.x0 + np.sqrt(variance) * rng.standard_normal(N_AUGMENTED)

    def make_filter(
        self, kind: str, Q: np.ndarray | None = None, x0: np.ndarray | None = None
    ) -> KalmanFilterBase:
        """A fresh filter of one of :data:`FILTER_KINDS` on this model (NaN rows skipped),
        with the model's process noise or ``Q`` (20 x 20), from the prior's mean or the
        initial estimate ``x0`` (20,)."""
        options: dict[str, Any] = {"missing": "skip"}
        if kind == "srukf":
            cls = SquareRootUKF
        elif kind == "srukf_small_alpha":
            cls, options["alpha"] = SquareRootUKF, 1e-3
        elif kind == "ekf":
            cls = ExtendedKalmanFilter
        elif kind == "ukf":
            cls = UnscentedKalmanFilter
        else:
            raise ValueError(f"kind must be one of {FILTER_KINDS}, got {kind!r}")
        filt = self.augmented.make_filter(cls, self.R, **options)
        if Q is not None:
            filt.Q = Q
        if x0 is not None:
            filt.x = x0
        return filt

    def make_alarmed_filter(
        self,
        kind: str,
        quiet_process_std: Sequence[float],
        *,
        window: int = ALARM_WINDOW,
        false_alarm: float = ALARM_FALSE_ALARM,
        x0: np.ndarray | None = None,
    ) -> InnovationTriggeredNoise:
        """A filter of :meth:`make_filter` on the process noise ``quiet_process_std`` (20,)
        until a χ² test of its innovations alarms, then on the model's own
        (:class:`~controllers.filters.adaptive.InnovationTriggeredNoise`). At the alarm the
        covariance of the flight states is opened by the prior's and that of the fault
        parameters by :data:`FAULT_JUMP_STD`: a fault restarts what the filter had learnt.
        ``x0``: the initial estimate, as for :meth:`make_filter`."""
        quiet = _checked_std(quiet_process_std, "quiet_process_std")
        opening = self.augmented.P0.copy()
        opening[N_FILTER_STATE:, N_FILTER_STATE:] = np.diag(FAULT_JUMP_STD**2)
        filt = self.make_filter(kind, x0=x0)
        return InnovationTriggeredNoise(
            filt,
            np.diag(quiet**2),
            filt.Q,
            window=window,
            false_alarm=false_alarm,
            alarm_covariance=opening,
        )

    def make_filterpy(self, x0: np.ndarray | None = None):
        """FilterPy's UKF on the same model (α = 1, β = 2, κ = 0), one model call per point,
        from the initial estimate ``x0`` (default: the prior's mean)."""
        from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

        model = self.augmented
        points = MerweScaledSigmaPoints(N_AUGMENTED, 1.0, 2.0, 0.0)
        reference = UnscentedKalmanFilter(
            N_AUGMENTED,
            len(self.channels),
            self.dt,
            hx=lambda z: model.hx(z[None])[0],
            fx=lambda z, dt, u: model.fx(z[None], u)[0],
            points=points,
        )
        reference.x = np.array(model.x0 if x0 is None else x0, dtype=float)
        reference.P = model.P0.copy()
        reference.Q, reference.R = model.Q.copy(), self.R.copy()
        # FilterPy's update uses the sigma points of the last predict; before the first one,
        # draw them from the prior (as our filters do at every update).
        reference.sigmas_f = points.sigma_points(reference.x, reference.P)
        return reference

    def truth(self, states, params):
        """Augmented truth (K, 20) from plant states (K, 19) and plant parameters (K, 10)."""
        return np.column_stack([to_filter_state(states), np.atleast_2d(params)[:, PARAMETER_INDEX]])

    def measurement(self, observation, fresh):
        """The filter's measurement: the observation with the channels of stale sensors NaN."""
        z = np.array(observation, dtype=float)
        z[~np.repeat(np.asarray(fresh, dtype=bool), self.sizes)] = np.nan
        return z
