"""The estimation map: where the square-root sigma-point filter beats the EKF on the F-15.

A :class:`Cell` is one combination of four axes, each with three levels:

- ``uncertainty``: the initial uncertainty, a scale s of today's. The truth's start is the
  environment's perturbation of the trim (roll, pitch, airspeed, body rates) multiplied by s
  (:class:`ScaledStartF15Env`), and the filters' prior covariance is s² times the model's
  (every flight state and the fault parameters), so that the prior stays as right as today's;
- ``manoeuvre``: the excitation flown (:class:`~controllers.f15.flights.Manoeuvre`): today's
  doublets, doublets four times larger, a rolling pull-up;
- ``sensors``: what the filters read: the full suite, the degraded one (both as the aircraft
  flies with them), or air data only (airspeed, α, β, altitude of the full suite: the aircraft
  still flies on the full suite, the filters see four of its channels);
- ``fault``: the left stabilator's fault (:data:`tether_env.scenarios.F15_FAULTS`).

Each seed of a cell is flown once and every filter of :data:`MAP_FILTERS` runs on that record
from one drawn initial estimate (:func:`~controllers.f15.flights.initial_estimate`), with a
prior model integrated as the truth is (common random numbers), so the comparison is paired by
seed. :func:`run_seed` does one seed, :func:`summarise_cell` the figures of a cell,
:func:`run_map` a list of cells on a pool.
"""

import copy
import dataclasses
import multiprocessing
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.stats

from controllers.f15.estimation import N_FILTER_STATE, F15EstimationModel
from controllers.f15.flights import (
    DETECTION_THRESHOLD,
    NEES_STATES,
    STATE_GROUPS,
    TRANSIENT_S,
    ExcitationSAS,
    FilterRun,
    FlightRecord,
    Manoeuvre,
    fly,
    initial_estimate,
    run_filter,
    summarise_runs,
)
from controllers.threads import pin_single_thread
from tether_env.envs.f15_fault import F15FaultEnv
from tether_env.physics.f15 import euler_from_quaternion, quaternion_from_euler
from tether_env.scenarios import (
    ESTIMATION_ONSET_S,
    ESTIMATION_TIME_S,
    F15_FAULTS,
    f15_scenario,
)

__all__ = [
    "BOOTSTRAP_SEED",
    "DIVERGENCE_NEES",
    "GRIDS",
    "LOAD_FACTOR_LIMITS",
    "MANOEUVRES",
    "MAP_CELLS",
    "MAP_FILTERS",
    "METRICS",
    "SENSOR_CHOICES",
    "UNCERTAINTY_SCALES",
    "Cell",
    "ScaledStartF15Env",
    "SeedResult",
    "paired_divergences",
    "paired_rmse_ratio",
    "run_map",
    "run_seed",
    "summarise_cell",
]

_DEG = np.pi / 180.0
_G = 32.174049
UNCERTAINTY_SCALES = {"today": 1.0, "3x": 3.0, "10x": 10.0}
MANOEUVRES = {
    "doublets": Manoeuvre(),
    "large_doublets": Manoeuvre(stabilator_doublet_deg=4.0, aileron_doublet_deg=8.0),
    "rolling_pull_up": Manoeuvre(pull_up_deg=20.0, pull_bank_deg=45.0),
}
AIR_DATA = ("airspeed", "alpha", "beta", "altitude")
SENSOR_CHOICES = ("full", "degraded", "air_data")
MAP_FILTERS = ("srukf", "srukf_small_alpha", "ekf")
REFERENCE_FILTER = "ekf"
# The figures whose RMSE ratio the map shows, and the window each is taken over: the fault
# parameters once the fault has settled (5 s after onset), the states over the whole flight.
METRICS = {
    "k_stabilator_left": "post_fault",
    "b_stabilator_left_deg": "post_fault",
    "airspeed_fps": "flight",
    "alpha_deg": "flight",
    "attitude_deg": "flight",
}
DIVERGENCE_NEES = 1e3
"""A run diverges when :func:`~controllers.f15.flights.run_filter` stops it (the filter raised,
or its velocity error passed 50 ft/s or its attitude error 10°) or when its NEES per flight
state exceeds this or is not finite at any step."""
LOAD_FACTOR_LIMITS = (-3.0, 9.0)
"""The F-15's limit load factors (g): a flight beyond them is counted as out of the envelope
(the environment itself ends a flight only on attitude, α and altitude)."""
BOOTSTRAP_SEED = 8
N_BOOTSTRAP = 2000


@dataclass(frozen=True)
class Cell:
    """One combination of the map's axes (each a key of its table above)."""

    uncertainty: str = "today"
    manoeuvre: str = "doublets"
    sensors: str = "full"
    fault: str = "locked"

    def __post_init__(self):
        for value, known in (
            (self.uncertainty, UNCERTAINTY_SCALES),
            (self.manoeuvre, MANOEUVRES),
            (self.sensors, SENSOR_CHOICES),
            (self.fault, F15_FAULTS),
        ):
            if value not in known:
                raise ValueError(f"unknown level {value!r}; known: {list(known)}")

    @property
    def name(self) -> str:
        return f"{self.uncertainty}/{self.manoeuvre}/{self.sensors}/{self.fault}"

    @classmethod
    def from_name(cls, name: str) -> "Cell":
        """The cell of :attr:`name` (``uncertainty/manoeuvre/sensors/fault``)."""
        parts = name.split("/")
        if len(parts) != 4:
            raise ValueError(f"a cell is uncertainty/manoeuvre/sensors/fault, got {name!r}")
        return cls(*parts)


GRIDS = {
    "uncertainty_x_manoeuvre": (
        ("uncertainty", tuple(UNCERTAINTY_SCALES)),
        ("manoeuvre", tuple(MANOEUVRES)),
    ),
    "sensors_x_fault": (("sensors", SENSOR_CHOICES), ("fault", tuple(F15_FAULTS))),
}
"""The design: two 3 x 3 maps through today's cell (full suite, lock, today's start and
doublets), each varying two axes with the other two at today's levels."""


def _grid_cells(rows, columns) -> list[Cell]:
    (row_axis, row_levels), (column_axis, column_levels) = rows, columns
    return [Cell(**{row_axis: r, column_axis: c}) for r in row_levels for c in column_levels]


MAP_CELLS = tuple(dict.fromkeys(c for grid in GRIDS.values() for c in _grid_cells(*grid)))
"""Every cell of :data:`GRIDS`, today's once (17 cells)."""


class ScaledStartF15Env(F15FaultEnv):
    """:class:`~tether_env.envs.f15_fault.F15FaultEnv` whose initial perturbation of the trim is
    ``start_scale`` times the one it draws (in roll and pitch, body velocity and rates).

    The draw itself is the environment's, from the same stream, so every scale of one seed
    perturbs in the same direction.
    """

    def __init__(self, start_scale: float = 1.0, **kwargs):
        super().__init__(**kwargs)
        self.start_scale = float(start_scale)

    def _start(self, x):
        if self.start_scale == 1.0:  # today's start, bit for bit
            return super()._start(x)
        trim, s = self.trim.x, self.start_scale
        scaled = trim + s * (x - trim)
        (roll, trim_roll), (pitch, trim_pitch), (yaw, _) = zip(
            euler_from_quaternion(x[6:10]), euler_from_quaternion(trim[6:10]), strict=True
        )
        scaled[6:10] = quaternion_from_euler(
            trim_roll[0] + s * (roll[0] - trim_roll[0]),
            trim_pitch[0] + s * (pitch[0] - trim_pitch[0]),
            yaw[0],
        )
        return super()._start(scaled)


@dataclass
class SeedResult:
    """One seed of one cell: the flight's envelope figures and every filter's run."""

    seed: int
    lost: bool  # the aircraft was lost in the flight
    alpha_max_deg: float
    load_factor: tuple[float, float]
    runs: dict[str, FilterRun]


@lru_cache(maxsize=4)
def _cell_setup(
    cell: Cell, episode_time: float, onset: tuple[float, float], process_std: tuple | None = None
):
    """The environment, the filters' model (prior scaled; process noise ``process_std``, the
    model's default when None) and the channels they read."""
    flown = "full" if cell.sensors == "air_data" else cell.sensors
    kwargs = f15_scenario(cell.fault, episode_time, onset, flown).env_kwargs
    env = ScaledStartF15Env(UNCERTAINTY_SCALES[cell.uncertainty], **kwargs)
    suite = env.config["sensors"]
    read = [i for i, s in enumerate(suite) if cell.sensors != "air_data" or s.name in AIR_DATA]
    model = F15EstimationModel(
        env.plant,
        [suite[i] for i in read],
        env.trim,
        dt=env.dt,
        process_std=process_std,
        substeps=env.physics_substeps,
    )
    scale = UNCERTAINTY_SCALES[cell.uncertainty]
    # A copy of the model whose prior is s² times the model's: its make_filter builds every
    # filter kind on the scaled prior.
    scaled = copy.copy(model)
    scaled.augmented = dataclasses.replace(model.augmented, P0=scale**2 * model.augmented.P0)
    sizes = np.array([s.size for s in suite])
    columns = np.concatenate([np.arange(sizes[:i].sum(), sizes[: i + 1].sum()) for i in read])
    return env, scaled, np.array(read), columns


def _restricted(record: FlightRecord, sensors, columns) -> FlightRecord:
    """The record as seen by filters reading only the sensors ``sensors`` (their ``columns``)."""
    return dataclasses.replace(
        record, observations=record.observations[:, columns], fresh=record.fresh[:, sensors]
    )


def run_seed(
    cell: Cell,
    seed: int,
    episode_time: float = ESTIMATION_TIME_S,
    onset: tuple[float, float] = ESTIMATION_ONSET_S,
    process_std: Sequence[float] | None = None,
) -> SeedResult:
    """Fly one seed of ``cell`` and run every filter of :data:`MAP_FILTERS` on the record
    (with the process noise ``process_std``: see :class:`F15EstimationModel`)."""
    noise = None if process_std is None else tuple(float(v) for v in process_std)
    env, model, sensors, columns = _cell_setup(cell, float(episode_time), tuple(onset), noise)
    sas = ExcitationSAS(
        env.plant, env.trim, env.config["sensors"], env.dt, MANOEUVRES[cell.manoeuvre]
    )
    record = fly(env, seed, sas)
    seen = _restricted(record, sensors, columns)
    runs, start = {}, initial_estimate(model, seed)
    for kind in MAP_FILTERS:
        run = run_filter(model.make_filter(kind, x0=start), model, seen)
        run.std = None  # not summarised: dropped to keep what the workers send back small
        runs[kind] = run
    out = env.plant.outputs(record.states[1:], record.commands, record.params[1:])
    load = -out["specific_force"][:, 2] / _G
    return SeedResult(
        seed=int(seed),
        lost=bool(record.lost),
        alpha_max_deg=float(np.max(out["alpha"]) / _DEG),
        load_factor=(float(load.min()), float(load.max())),
        runs=runs,
    )


def _squared_errors(run: FilterRun) -> dict[str, np.ndarray]:
    """Per metric of :data:`METRICS`, the squared errors of one run in its window (report
    units; NaN where the filter had stopped)."""
    velocity, error = run.estimates[:, 1:4], run.errors[:, 1:4]
    true = velocity - error
    speed = np.linalg.norm(velocity, axis=1) - np.linalg.norm(true, axis=1)
    alpha = np.arctan2(velocity[:, 2], velocity[:, 0]) - np.arctan2(true[:, 2], true[:, 0])
    columns, scale = STATE_GROUPS["attitude_deg"]
    values = {
        "k_stabilator_left": run.errors[:, N_FILTER_STATE],
        "b_stabilator_left_deg": run.errors[:, N_FILTER_STATE + 2] / _DEG,
        "airspeed_fps": speed,
        "alpha_deg": alpha / _DEG,
        "attitude_deg": run.errors[:, columns] * scale,
    }
    post = run.t >= run.onset + TRANSIENT_S
    out = {}
    for name, window in METRICS.items():
        v = values[name] if window == "flight" else values[name][post]
        out[name] = np.ravel(v) ** 2
    return out


def _diverged(run: FilterRun) -> bool:
    ran = np.isfinite(run.estimates[:, 0])
    nees = run.nees[ran] / NEES_STATES.size
    return bool(run.diverged or np.any(~np.isfinite(nees)) or np.any(nees > DIVERGENCE_NEES))


def paired_rmse_ratio(sse_a, sse_b, count) -> dict:
    """RMSE ratio of filter a to filter b over seeds, with a paired bootstrap 95 % interval.

    ``sse_a``, ``sse_b``: each seed's sum of squared errors of a metric, ``count`` the number
    of terms in each (the same for both filters: they ran on the same record). The ratio is
    sqrt(Σ sse_a / Σ sse_b), the pooled RMSEs' ratio; the interval is SciPy's percentile
    bootstrap resampling the seeds, the same seeds for both filters (``paired=True``).
    """
    sse_a, sse_b = np.asarray(sse_a, float), np.asarray(sse_b, float)
    n_seeds = sse_a.size
    if n_seeds == 0 or np.sum(count) == 0 or np.sum(sse_b) == 0.0:
        return {"ratio": None, "ci95": None, "seeds": int(n_seeds)}
    ratio = float(np.sqrt(sse_a.sum() / sse_b.sum()))
    if n_seeds < 2:
        return {"ratio": ratio, "ci95": None, "seeds": 1}

    def statistic(a, b, axis=-1):
        return np.sqrt(np.sum(a, axis=axis) / np.sum(b, axis=axis))

    if np.allclose(sse_a, ratio**2 * sse_b, rtol=1e-12, atol=0.0):
        # Every resample gives the same ratio; SciPy's bootstrap warns of a degenerate sample.
        interval = (ratio, ratio)
    else:
        result = scipy.stats.bootstrap(
            (sse_a, sse_b),
            statistic,
            paired=True,
            vectorized=True,
            n_resamples=N_BOOTSTRAP,
            method="percentile",
            random_state=np.random.default_rng(BOOTSTRAP_SEED),
        )
        interval = (result.confidence_interval.low, result.confidence_interval.high)
    return {"ratio": ratio, "ci95": [float(v) for v in interval], "seeds": int(n_seeds)}


def paired_divergences(ours: Sequence[bool], reference: Sequence[bool]) -> dict:
    """Seeds where only one of two filters diverged, and the exact two-sided sign test of
    whether one diverges more often (SciPy's ``binomtest`` on the discordant seeds, p = 1/2:
    the paired test for two proportions, McNemar's exact form)."""
    ours, reference = np.asarray(ours, bool), np.asarray(reference, bool)
    only_ours, only_reference = int(np.sum(ours & ~reference)), int(np.sum(reference & ~ours))
    discordant = only_ours + only_reference
    p_value = scipy.stats.binomtest(only_ours, discordant).pvalue if discordant else 1.0
    winner = None
    if p_value < 0.05:
        winner = "ours" if only_reference > only_ours else "reference"
    return {
        "only_ours": only_ours,
        "only_reference": only_reference,
        "p_value": float(p_value),
        "winner": winner,
    }


def summarise_cell(
    cell: Cell, results: Sequence[SeedResult], detection_threshold: float = DETECTION_THRESHOLD
) -> dict:
    """The figures of one cell over its seeds (a JSON-ready dict), with the fault detector
    k̂_left < ``detection_threshold``.

    - ``flights_lost``: flights the environment ended (loss of control); ``out_of_envelope``:
      flights whose load factor left :data:`LOAD_FACTOR_LIMITS`; ``alpha_max_deg`` and
      ``load_factor``: the extremes over the seeds.
    - ``filters``: per filter, :func:`~controllers.f15.flights.summarise_runs`'s ANEES (per
      window), detection time and fallbacks, ``divergences`` (see :data:`DIVERGENCE_NEES`) and
      the pooled RMSE of each metric of :data:`METRICS` over the paired seeds.
    - ``ratios``: per SR-UKF kind, per metric, :func:`paired_rmse_ratio` against the EKF over
      the seeds where neither filter diverged; ``winner``: the filter whose RMSE is lower
      when the interval excludes 1 (None when it does not); ``divergence_tests``: per SR-UKF
      kind, :func:`paired_divergences` against the EKF.
    """
    results = sorted(results, key=lambda r: r.seed)
    diverged = {k: [_diverged(r.runs[k]) for r in results] for k in MAP_FILTERS}
    paired = [i for i in range(len(results)) if not any(d[i] for d in diverged.values())]
    squares = {k: [_squared_errors(results[i].runs[k]) for i in paired] for k in MAP_FILTERS}
    filters = {}
    for kind in MAP_FILTERS:
        summary = summarise_runs([r.runs[kind] for r in results], detection_threshold)
        pooled = {}
        for metric in METRICS:
            values = np.concatenate([s[metric] for s in squares[kind]]) if paired else []
            pooled[metric] = float(np.sqrt(np.mean(values))) if len(values) else None
        filters[kind] = {
            "anees": summary["anees"],
            "anees_band": summary["anees_band"],
            "t_detect_s": summary["t_detect_s"],
            "fallbacks": summary["fallbacks"],
            "divergences": int(sum(diverged[kind])),
            "rmse": pooled,
        }
    ratios, divergence_tests = {}, {}
    for kind in MAP_FILTERS:
        if kind == REFERENCE_FILTER:
            continue
        ratios[kind] = {}
        for metric in METRICS:
            a = [np.sum(s[metric]) for s in squares[kind]]
            b = [np.sum(s[metric]) for s in squares[REFERENCE_FILTER]]
            count = [s[metric].size for s in squares[kind]]
            entry = paired_rmse_ratio(a, b, count)
            low, high = entry["ci95"] or (None, None)
            entry["winner"] = (
                kind if high is not None and high < 1.0
                else REFERENCE_FILTER if low is not None and low > 1.0
                else None
            )  # fmt: skip
            ratios[kind][metric] = entry
        divergence_tests[kind] = paired_divergences(diverged[kind], diverged[REFERENCE_FILTER])
    loads = np.array([r.load_factor for r in results])
    low, high = LOAD_FACTOR_LIMITS
    return {
        "cell": dataclasses.asdict(cell),
        "seeds": [r.seed for r in results],
        "flights_lost": int(sum(r.lost for r in results)),
        "out_of_envelope": int(np.sum((loads[:, 0] < low) | (loads[:, 1] > high))),
        "alpha_max_deg": float(max(r.alpha_max_deg for r in results)),
        "load_factor": [float(loads[:, 0].min()), float(loads[:, 1].max())],
        "filters": filters,
        "ratios": ratios,
        "divergence_tests": divergence_tests,
    }


_worker_thread_limit = None


def _pin_worker():
    global _worker_thread_limit
    _worker_thread_limit = pin_single_thread()  # the limit holds while the limiter lives


def _run_task(task):
    cell, seed, *options = task
    return cell, run_seed(cell, seed, *options)


def run_map(
    cells: Sequence[Cell],
    seeds: Sequence[int],
    workers: int = 1,
    episode_time: float = ESTIMATION_TIME_S,
    onset: tuple[float, float] = ESTIMATION_ONSET_S,
    progress: Callable[[], None] | None = None,
    process_std: Sequence[float] | None = None,
    detection_threshold: float = DETECTION_THRESHOLD,
) -> dict[str, dict]:
    """:func:`summarise_cell` of every cell over ``seeds``, by cell name.

    One task per (cell, seed) on ``workers`` processes (each pinned to one thread); a cell is
    summarised as soon as its last seed is back, so only a few cells' runs are held at once.
    The figures do not depend on ``workers``. ``progress`` is called once per finished task;
    ``process_std``: the filters' process noise (the model's default when None);
    ``detection_threshold``: the fault detector's threshold on k̂_left.
    """
    seeds = [int(s) for s in seeds]
    options = (float(episode_time), tuple(onset), process_std)
    tasks = [(cell, seed, *options) for cell in cells for seed in seeds]
    pending: dict[Cell, list[SeedResult]] = {cell: [] for cell in cells}
    out = {}

    def collect(results):
        for cell, result in results:
            pending[cell].append(result)
            if len(pending[cell]) == len(seeds):
                out[cell.name] = summarise_cell(cell, pending.pop(cell), detection_threshold)
            if progress is not None:
                progress()

    if workers <= 1:
        collect(map(_run_task, tasks))
    else:
        context = multiprocessing.get_context("spawn")
        with context.Pool(workers, initializer=_pin_worker) as pool:
            collect(pool.imap_unordered(_run_task, tasks))
    return {cell.name: out[cell.name] for cell in cells}
