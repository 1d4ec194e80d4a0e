"""Estimation flights of the F-15 and the figures of merit of the filters run on them.

:class:`ExcitationSAS` is the control law flown during estimation: a stability augmentation on
the measured rates and attitude with stabilator and aileron doublets (and optionally pull-ups,
:class:`Manoeuvre`), which make the multiplicative gains ``k`` observable. :func:`fly` records
one flight, :func:`run_filter` runs a filter on it and :func:`summarise_runs` computes the
benchmark figures.
"""

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.stats

from controllers.evaluation import rollout
from controllers.f15.estimation import (
    N_AUGMENTED,
    N_FILTER_STATE,
    F15EstimationModel,
)
from tether_env.envs.episode_end import ended_in_loss
from tether_env.envs.f15_fault import action_to_command, command_to_action
from tether_env.physics.f15 import F15Plant, euler_from_quaternion_analytic
from tether_env.physics.f15_sensors import sensor_layout

__all__ = [
    "WINDOWS",
    "ExcitationSAS",
    "FilterRun",
    "FlightRecord",
    "Manoeuvre",
    "detection_delay",
    "fault_signature",
    "fly",
    "initial_estimate",
    "run_filter",
    "summarise_runs",
]

_DEG = np.pi / 180.0
WINDOWS = ("pre_fault", "transient", "post_fault")
# The NEES is taken over the flight state the benchmark reports (altitude, body velocity,
# attitude, rates); power and surface states are nearly deterministic given the commands.
NEES_STATES = np.arange(10)
TRANSIENT_S = 5.0
DETECTION_THRESHOLD = 0.5
"""Default threshold of the fault detector k̂_left < T: halfway between a healthy gain and a
dead surface. A tuned estimation row carries its own, chosen on training flights."""

# Filter-state indices of the groups reported, and the scale that turns them into report units.
STATE_GROUPS = {
    "velocity_fps": ([1, 2, 3], 1.0),
    "rates_deg_s": ([7, 8, 9], 1.0 / _DEG),
    "attitude_deg": ([4, 5, 6], 1.0 / _DEG),
    "altitude_ft": ([0], 1.0),
}
PARAMETER_UNITS = {
    "k_stabilator_left": 1.0,
    "k_stabilator_right": 1.0,
    "b_stabilator_left_deg": 1.0 / _DEG,
    "b_stabilator_right_deg": 1.0 / _DEG,
}


@dataclass(frozen=True)
class Manoeuvre:
    """The excitation :class:`ExcitationSAS` flies in every 4 s period (degrees).

    A stabilator doublet of ±``stabilator_doublet_deg`` from 0.5 s into the period (0.5 s each
    side) and an aileron doublet of ±``aileron_doublet_deg`` from 2.5 s. With ``pull_up_deg``
    > 0 the pitch reference also steps up by that much from 0.5 s to 2.0 s (a pull-up: the
    attitude loop pulls the nose up, α and the load factor rise, then it pushes back) and the
    bank reference by ``pull_bank_deg`` over the same 1.5 s (banked, the pull turns the flight
    path: a rolling pull-out when the bank is released). The default is the benchmark's
    excitation: small doublets, no pull-up.
    """

    stabilator_doublet_deg: float = 1.0
    aileron_doublet_deg: float = 2.0
    pull_up_deg: float = 0.0
    pull_bank_deg: float = 0.0


def _doublet(phase: float, start: float, amplitude: float) -> float:
    if start <= phase < start + 0.5:
        return amplitude
    if start + 0.5 <= phase < start + 1.0:
        return -amplitude
    return 0.0


class ExcitationSAS:
    """Stability augmentation with doublets, flown while the filters estimate (SB3 ``predict``).

    On the measured signals only: stabilator = trim + 0.5 q + 1.0 (θ − θ_ref), with θ_ref the
    trim pitch plus 0.002 rad per ft of altitude error (clipped to ±3°) plus the manoeuvre's
    pull-up; aileron = −0.3 p − 0.5 (φ − φ_ref), φ_ref the manoeuvre's bank; rudder = 0.5 r;
    throttle = trim − 0.005 per ft/s of airspeed error (gains in rad per rad, rad/s and ft).
    Excitation: :class:`Manoeuvre` (by default, every 4 s, a stabilator doublet ±1° (0.5 s each
    side) from 0.5 s into the period and an aileron doublet ±2° from 2.5 s). The same schedule
    in every seed.

    Parameters
    ----------
    plant : F15Plant
    trim : TrimResult
    sensors : sequence of Sensor
        Suite of the observations (it needs airspeed, body_rates, attitude, altitude).
    dt : float
        Control period (the clock advances by it per call).
    manoeuvre : Manoeuvre
        The excitation flown.
    """

    def __init__(
        self,
        plant: F15Plant,
        trim,
        sensors: Sequence,
        dt: float = 0.02,
        manoeuvre: Manoeuvre = Manoeuvre(),
    ):
        self.plant, self.trim, self.dt = plant, trim, float(dt)
        self.manoeuvre = manoeuvre
        self._slices = sensor_layout(sensors)
        _, self._pitch_trim, _ = (
            float(a[0]) for a in euler_from_quaternion_analytic(trim.x[None, 6:10])
        )
        self.time = 0.0

    def doublets(self, t: float) -> tuple[float, float]:
        """Stabilator and aileron excitation (rad) at time t."""
        phase, m = t % 4.0, self.manoeuvre
        return (
            _doublet(phase, 0.5, m.stabilator_doublet_deg * _DEG),
            _doublet(phase, 2.5, m.aileron_doublet_deg * _DEG),
        )

    def pull(self, t: float) -> tuple[float, float]:
        """Pitch and bank reference offsets (rad) of the pull-up at time t."""
        if 0.5 <= t % 4.0 < 2.0:
            return self.manoeuvre.pull_up_deg * _DEG, self.manoeuvre.pull_bank_deg * _DEG
        return 0.0, 0.0

    def command(self, observation, t: float) -> np.ndarray:
        """Physical control (5,) from one observation."""
        s, trim = self._slices, self.trim
        p, q, r = observation[s["body_rates"]]
        roll, pitch, _ = observation[s["attitude"]]
        altitude_error = observation[s["altitude"]][0] - trim.x[2]
        speed_error = observation[s["airspeed"]][0] - np.linalg.norm(trim.x[3:6])
        pitch_pull, bank_pull = self.pull(t)
        pitch_ref = (
            self._pitch_trim + np.clip(-0.002 * altitude_error, -3 * _DEG, 3 * _DEG) + pitch_pull
        )
        stab_doublet, aileron_doublet = self.doublets(t)
        stabilator = trim.stabilator + 0.5 * q + 1.0 * (pitch - pitch_ref) + stab_doublet
        aileron = -0.3 * p - 0.5 * (roll - bank_pull) + aileron_doublet
        throttle = np.clip(trim.throttle - 0.005 * speed_error, 0.0, 1.0)
        return np.array([stabilator, stabilator, aileron, 0.5 * r, throttle])

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        if episode_start is not None and np.any(episode_start):
            self.time = 0.0
        action = command_to_action(self.command(np.asarray(observation), self.time), self.plant)
        self.time += self.dt
        return np.clip(action, -1.0, 1.0).astype(np.float32), state


@dataclass
class FlightRecord:
    """One episode flown with :class:`ExcitationSAS`: what every filter is run on.

    ``observations``, ``fresh`` (per sensor), ``states``, ``params`` and ``t`` have one row per
    observation (T + 1); ``commands`` (the physical control applied) one per step (T).
    """

    t: np.ndarray
    observations: np.ndarray
    fresh: np.ndarray
    commands: np.ndarray
    states: np.ndarray
    params: np.ndarray
    onset: float
    lost: bool  # the aircraft was lost (the episode ended in a loss of control)

    def head(self, n_steps: int) -> "FlightRecord":
        """The record of the first ``n_steps`` steps."""
        rows = slice(0, n_steps + 1)
        return FlightRecord(
            self.t[rows], self.observations[rows], self.fresh[rows], self.commands[:n_steps],
            self.states[rows], self.params[rows], self.onset, self.lost,
        )  # fmt: skip


def fly(env, seed: int, sas: ExcitationSAS) -> FlightRecord:
    """Fly one episode of an :class:`~tether_env.envs.f15_fault.F15FaultEnv` with the SAS."""
    episode = rollout(env, sas, seed=seed)
    infos = episode.infos
    plant = env.unwrapped.plant
    return FlightRecord(
        t=np.array([i["time"] for i in infos]),
        observations=np.array(episode.observations),
        fresh=np.array([i["sensor_fresh"] for i in infos]),
        commands=action_to_command(np.clip(np.array(episode.actions), -1, 1), plant),
        states=np.array([i["state"] for i in infos]),
        params=np.array([i["fault_parameters"] for i in infos]),
        onset=float(infos[0]["fault"]["faults"][0]["onset"]),
        lost=ended_in_loss(episode.infos[-1]),
    )


def fault_signature(record: FlightRecord) -> np.ndarray:
    """|u − (k u + b)| of the left stabilator at every step (rad): how far the deflection the
    fault imposes lies from the one the command asks for, the only way the fault shows in the
    flight. Zero before the onset; for a lock it is the command's distance from the locked
    position, so a lock is unobservable while the command stays where the surface stuck.
    ``k`` and ``b`` are the true fault parameters in force during each step."""
    k, b = record.params[:-1, 0], record.params[:-1, 4]
    command = record.commands[:, 0]
    return np.abs(command - (k * command + b))


def detection_delay(run: "FilterRun", threshold: float = DETECTION_THRESHOLD) -> float | None:
    """Seconds from the onset to the first estimate of the left stabilator's k below
    ``threshold`` (in (0, 1): between a dead surface and a healthy one) at or after it; None
    if it never falls below."""
    if not 0.0 < threshold < 1.0:
        raise ValueError(f"the detection threshold must lie in (0, 1), got {threshold}")
    k_hat = run.estimates[:, N_FILTER_STATE]
    alarm = np.flatnonzero((run.t >= run.onset) & (k_hat < threshold))
    return float(run.t[alarm[0]] - run.onset) if alarm.size else None


INITIAL_ESTIMATE_STREAM = 1
"""Spawn key of a seed's random stream that draws the filters' initial estimate (the
environment draws its start from the seed's root stream)."""


def initial_estimate(model: F15EstimationModel, seed: int) -> np.ndarray:
    """The filters' initial estimate on the flight of ``seed``
    (:meth:`~controllers.f15.estimation.F15EstimationModel.draw_initial_estimate`), from a
    stream of the seed independent of the environment's."""
    stream = np.random.SeedSequence(seed, spawn_key=(INITIAL_ESTIMATE_STREAM,))
    return model.draw_initial_estimate(np.random.default_rng(stream))


@dataclass
class FilterRun:
    """A filter's estimates over one :class:`FlightRecord` and what went wrong."""

    t: np.ndarray
    onset: float
    estimates: np.ndarray
    errors: np.ndarray
    nees: np.ndarray
    std: np.ndarray | None = None
    nis: list = field(default_factory=list)
    step_ms: list = field(default_factory=list)
    fallbacks: int = 0
    diverged: bool = False


def run_filter(filt, model: F15EstimationModel, record: FlightRecord, filterpy: bool = False):
    """Run a filter (ours, or FilterPy's with ``filterpy=True``) over a record.

    A filter diverges when it raises (a non-finite model value, a failed repair) or when its
    velocity error exceeds 50 ft/s or its attitude error 10°; the run stops there.
    """
    truth = model.truth(record.states, record.params)
    n_steps = len(record.t)
    estimates = np.full((n_steps, N_AUGMENTED), np.nan)
    nees = np.full(n_steps, np.nan)
    run = FilterRun(record.t, record.onset, estimates, truth * np.nan, nees, estimates.copy())
    for i in range(n_steps):
        z = model.measurement(record.observations[i], record.fresh[i])
        start = time.perf_counter()
        try:
            if i > 0:
                if filterpy:
                    filt.predict(u=record.commands[i - 1])
                else:
                    filt.predict(record.commands[i - 1])
            if filterpy:
                if np.all(np.isfinite(z)):
                    filt.update(z)
                    run.nis.append(float(filt.mahalanobis**2) / z.size)
                elif np.any(np.isfinite(z)):
                    raise ValueError("FilterPy needs all sensors fresh together")
            elif np.any(np.isfinite(z)):
                filt.update(z)
                run.nis.append(filt.nis / np.count_nonzero(np.isfinite(z)))
        except (ValueError, np.linalg.LinAlgError):
            run.diverged = True
            break
        run.step_ms.append(1e3 * (time.perf_counter() - start))
        x, P = np.array(filt.x), np.array(filt.P)
        estimates[i] = x
        run.std[i] = np.sqrt(np.clip(np.diagonal(P), 0.0, None))
        error = x - truth[i]
        run.errors[i] = error
        e = error[NEES_STATES]
        try:
            nees[i] = e @ np.linalg.solve(P[np.ix_(NEES_STATES, NEES_STATES)], e)
        except np.linalg.LinAlgError:
            nees[i] = np.inf
        if np.linalg.norm(error[1:4]) > 50.0 or np.max(np.abs(error[4:7])) > 10 * _DEG:
            run.diverged = True
            break
    if not filterpy:
        run.fallbacks = filt.stats.fallbacks
    return run


def _window_masks(t, onset):
    return {
        "pre_fault": t < onset,
        "transient": (t >= onset) & (t < onset + TRANSIENT_S),
        "post_fault": t >= onset + TRANSIENT_S,
    }


def _rmse(runs, columns, scale):
    out = {}
    for window in WINDOWS:
        squares = [
            (run.errors[_window_masks(run.t, run.onset)[window]][:, columns] * scale) ** 2
            for run in runs
        ]
        values = np.concatenate([s.ravel() for s in squares])
        values = values[np.isfinite(values)]
        out[window] = float(np.sqrt(values.mean())) if values.size else None
    return out


def _alpha_errors(run):
    est, err = run.estimates[:, 1:4], run.errors[:, 1:4]
    true = est - err
    return np.arctan2(est[:, 2], est[:, 0]) - np.arctan2(true[:, 2], true[:, 0])


def summarise_runs(
    runs: Sequence[FilterRun], detection_threshold: float = DETECTION_THRESHOLD
) -> dict:
    """Benchmark figures of one filter over the runs of one scenario (a JSON-ready dict).

    - ``rmse``: per state group (velocity, rates, attitude, altitude, α) and per fault parameter,
      per window (pre-fault, the 5 s transient after onset, post-fault); over every run, step and
      component of the group.
    - ``anees``: per window, the mean over steps of the Monte Carlo average NEES / n of the
      n = 10 flight states (altitude, u, v, w, roll, pitch, yaw, p, q, r);
      ``anees_band``: its two-sided 95 % χ² band for N runs, [χ²(0.025), χ²(0.975)] / (N n)
      with N n degrees of freedom; ``share_in_band``: per window, the share of runs whose own
      time-averaged NEES / n lies in that band (lenient for one run: time-averaging narrows it).
    - ``anis``: mean NIS per measured channel over every update (1 for a consistent filter).
    - ``t_detect_s``: time from onset to the first k̂ of the left stabilator below
      ``detection_threshold`` (median, max over detected runs, and the count missed);
      ``false_alarms``: runs in which any estimated stabilator k fell below it before the
      onset; ``detection_threshold``: the threshold.
    - ``ms_per_step``: wall time of predict + update (median, p95); ``fallbacks``: numerical
      fallbacks counted by the filter; ``divergences``: runs that diverged (see
      :func:`run_filter`).
    """
    n_runs = len(runs)
    rmse = {name: _rmse(runs, cols, scale) for name, (cols, scale) in STATE_GROUPS.items()}
    alpha_runs = [
        FilterRun(r.t, r.onset, r.estimates, _alpha_errors(r)[:, None], r.nees) for r in runs
    ]
    rmse["alpha_deg"] = _rmse(alpha_runs, [0], 1.0 / _DEG)
    for j, (name, scale) in enumerate(PARAMETER_UNITS.items()):
        rmse[name] = _rmse(runs, [N_FILTER_STATE + j], scale)

    dof = n_runs * NEES_STATES.size
    band = [float(scipy.stats.chi2.ppf(q, dof) / dof) for q in (0.025, 0.975)]
    anees, share = {}, {}
    for window in WINDOWS:
        per_run = [r.nees[_window_masks(r.t, r.onset)[window]] for r in runs]
        per_run = [v[np.isfinite(v)] / NEES_STATES.size for v in per_run]
        length = min((len(v) for v in per_run), default=0)
        if length == 0:
            anees[window], share[window] = None, None
            continue
        average = np.mean([v[:length] for v in per_run], axis=0)
        anees[window] = float(average.mean())
        inside = [band[0] <= v.mean() <= band[1] for v in per_run if len(v)]
        share[window] = float(np.mean(inside))

    detections, missed, false_alarms = [], 0, 0
    for r in runs:
        k_hat = r.estimates[:, N_FILTER_STATE : N_FILTER_STATE + 2]
        if np.any(k_hat[r.t < r.onset] < detection_threshold):
            false_alarms += 1
        delay = detection_delay(r, detection_threshold)
        if delay is None:
            missed += 1
        else:
            detections.append(delay)
    steps = np.concatenate([r.step_ms for r in runs])
    nis = np.concatenate([r.nis for r in runs]) if runs else np.empty(0)
    return {
        "seeds": n_runs,
        "rmse": rmse,
        "anees": anees,
        "anees_band": band,
        "share_in_band": share,
        "anis": float(np.mean(nis)) if nis.size else None,
        "t_detect_s": {
            "median": float(np.median(detections)) if detections else None,
            "max": float(np.max(detections)) if detections else None,
            "missed": missed,
        },
        "false_alarms": false_alarms,
        "detection_threshold": detection_threshold,
        "ms_per_step": {
            "median": float(np.median(steps)),
            "p95": float(np.percentile(steps, 95)),
        },
        "fallbacks": int(sum(r.fallbacks for r in runs)),
        "divergences": int(sum(r.diverged for r in runs)),
    }
