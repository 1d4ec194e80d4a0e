"""F-15 fault estimation benchmark: the square-root filter against the EKF, UKF and FilterPy.

Monte Carlo on ``tether_env/F15Fault-v0``: each seed is flown once with the excitation SAS
(:class:`controllers.f15.ExcitationSAS`), and every filter runs on that same record
(same seeds, same noise). The filters estimate the 16 flight states and the gain k and offset b
of both stabilator halves (random walks in an augmented state).

Scenarios:

- A: full sensors at 50 Hz (airspeed, α, β, rates, attitude, altitude, accelerometers); the left
  stabilator locks where it is at a time drawn uniformly in [6, 10] s.
- B: degraded sensors at 10 Hz (no vanes, no accelerometers); the left stabilator goes hard over
  to +5° at the same times (the SAS alone loses the aircraft at +10°).
- A_jsbsim, the robustness row: scenario A with JSBSim's own f15 as the truth plant
  (:class:`tether_env.envs.f15_jsbsim.JSBSimF15FaultEnv`; the fault is realised through JSBSim's
  surface commands), our model inside the SAS and, in the filters, its JSBSim-faithful twin
  (:data:`FAITHFUL_PRIOR`): model mismatch.

Prior model and start: where the truth is our plant (A, B) the filters integrate it with its
own RK4 step, so that before the fault their prior model is exact and a consistency test
measures the filter and its noise, not the integrator (A_jsbsim keeps one step per period:
model error is what that row measures). Each flight's filters start from one initial estimate
drawn from the part of the prior the environment's start leaves unperturbed
(:meth:`controllers.f15.F15EstimationModel.draw_initial_estimate`), so that the initial error
has the prior's covariance, as the ANEES's χ² band assumes; on the trim, 4 of the 10 flight
states a NEES counts would start exact and the ANEES at 0.6.

Process noise: ``--tune`` fits the process noise of each row by maximum likelihood of the SR-UKF's
innovations (:func:`controllers.filters.tuning.tune_process_noise`, one scale per block of
:data:`controllers.f15.estimation.PROCESS_NOISE_GROUPS`) over whole training flights
:data:`TRAINING_SEEDS`, the fault included; then chooses the fault detector's threshold on
k̂_left among :data:`DETECTION_THRESHOLDS` together with a cap on the random walk of the
stabilator gains, where the likelihood's lets the estimated gain fall below the threshold before
the fault, on the training flights :data:`QUIET_SEEDS` (:func:`tune_detection`: the likelihood
does not see false alarms; the threshold with the shortest longest detection delay); and writes
them to :data:`PROCESS_NOISE_FILE`. Every filter of the row then runs with the capped noise and
is judged with the chosen threshold (``--noise tuned``, the default; ``--noise default`` runs
the model's untuned values and the default threshold). The training flights are disjoint from
the evaluation seeds.

``--noise switched`` runs two regimes switched by each filter's own fault alarm
(:meth:`controllers.f15.F15EstimationModel.make_alarmed_filter`): the tuned noise times one
common scale until the NIS summed over the filter's last 10 updates exceeds the χ² quantile of
false-alarm probability 1e-4, the tuned noise after it. The scale (``--tune``, or ``--tune
quiet`` alone) brings the ANEES of the 10 flight states to 1 over the pre-fault part of the
training flights :data:`QUIET_SEEDS` (the NEES criterion: the likelihood of the innovations is
flat there, its optimum at the bound, since the truth has no process noise before the fault).

Filters: our SR-UKF (α = 1), our SR-UKF with α = 1e-3, our EKF (complex-step Jacobians), our
UKF, and FilterPy's UKF (α = 1; it calls the model once per sigma point, so by default it runs on
the first seed only, ``--filterpy-seeds``, and not in the robustness row: it checks the filter,
not the plant; ``--filterpy-steps`` shortens its runs). Prints two tables per scenario, the
errors and the consistency (ANEES and ANIS per window with the share of steps inside their 95 %
χ² bands, :func:`consistency`), and a line on the SR-UKF's detection delays against the
fault's signature (:func:`detection_by_seed`); ``--json`` writes the figures, ``--plot DIR`` the
figures of one seed, RMSE bars and the detection delays against the signature.
"""

import argparse
import io
import json
import sys
from pathlib import Path

import numpy as np
import scipy.stats

from agents.cli import positive
from controllers.threads import pin_single_thread
from tether_env.scenarios import (
    ESTIMATION_ONSET_S,
    ESTIMATION_SCENARIOS,
    ESTIMATION_TIME_S,
    f15_scenario,
)

_DEG = np.pi / 180.0
SCENARIOS = {
    "A": ("estimation_A", "ours"),
    "B": ("estimation_B", "ours"),
    "A_jsbsim": ("estimation_A", "jsbsim"),
}
"""The rows: a named scenario of :mod:`tether_env.scenarios` and the truth plant."""
FILTER_LABELS = {
    "srukf": "SR-UKF a=1",
    "srukf_small_alpha": "SR-UKF a=1e-3",
    "ekf": "EKF",
    "ukf": "UKF",
    "filterpy_ukf": "FilterPy UKF",
}
TRUTH_LABELS = {"ours": "ours (F15Plant)", "jsbsim": "JSBSim's f15"}
FAITHFUL_PRIOR = {"A_jsbsim"}
"""Rows whose filters predict with :meth:`~tether_env.physics.f15.F15Params.jsbsim_faithful`
(JSBSim's sign of CLq, its gravity and rotating Earth) rather than the environment's plant:
with JSBSim as the truth it divides the pre-fault ANEES by about 5 before any tuning."""
DETECTION_WINDOW_S = 1.5
"""Seconds after the onset over which a detection is judged against the fault's signature
(:func:`detection_by_seed`)."""
TRAINING_SEEDS = (1000, 1001)
"""Seeds of the flights the process noise is tuned on; evaluation seeds must not meet them."""
QUIET_SEEDS = tuple(range(1000, 1030))
"""Training flights whose pre-fault parts scale the quiet regime's noise (30: a flight's steps
are strongly correlated, so that its mean NEES scatters about as one χ² draw)."""
PROCESS_NOISE_FILE = Path(__file__).with_name("estimation_process_noise.json")
"""The tuned process noise per row, written by ``--tune``."""
TUNED_FILTER = "srukf"
"""The filter whose innovations are fitted; every filter of a row runs with its Q. In A and B
the filters' figures at that Q agree to the digits shown (the EKF would cost 7 times as much to
tune for nothing); in A_jsbsim the SR-UKF with α = 1e-3 and the EKF are not fit for the
SR-UKF's large velocity noise (post-fault ANEES 2.4 against its 0.69; see docs/filters.md) and
would need their own tuning."""


def make_env(scenario: str, episode_time: float, onset=ESTIMATION_ONSET_S):
    """The environment of a row: its named scenario at ``episode_time`` s with the fault's
    onset drawn in ``onset``, on our plant or JSBSim's f15."""
    name, truth = SCENARIOS[scenario]
    fault, sensors = ESTIMATION_SCENARIOS[name]
    kwargs = f15_scenario(fault, episode_time, onset, sensors).env_kwargs
    if truth == "jsbsim":
        from tether_env.envs.f15_jsbsim import JSBSimF15FaultEnv as environment
    else:
        from tether_env.envs.f15_fault import F15FaultEnv as environment
    return environment(**kwargs)


def make_model(scenario: str, env, process_std=None):
    """The filters' model of a row's environment, with process noise ``process_std``: the
    environment's plant, integrated with its own RK4 step where it is the truth (so that the
    prior is exact before the fault), or for :data:`FAITHFUL_PRIOR` rows its JSBSim-faithful
    twin in one step per period (the trim, the SAS and the fault stay the environment's)."""
    from controllers.f15 import F15EstimationModel
    from tether_env.physics.f15 import F15Params, F15Plant

    plant, substeps = env.plant, env.physics_substeps
    if scenario in FAITHFUL_PRIOR:
        plant, substeps = F15Plant(F15Params.jsbsim_faithful()), 1
    suite = env.config["sensors"]
    return F15EstimationModel(
        plant, suite, env.trim, dt=env.dt, process_std=process_std, substeps=substeps
    )


def load_tuned_row(scenario: str, path: Path = PROCESS_NOISE_FILE, *, quiet: bool = False) -> dict:
    """A row's entry of ``--tune``'s file: its alert process noise (``process_std``, 20
    standard deviations), with ``quiet`` also its quiet regime's, and what else was tuned."""
    entry = json.loads(path.read_text()).get(scenario, {}) if path.exists() else {}
    regimes = {"alert": entry, "quiet": entry.get("quiet", {})} if quiet else {"alert": entry}
    for regime, part in regimes.items():
        if "process_std" not in part:
            raise ValueError(
                f"no tuned {regime} process noise for {scenario!r} in {path}; run "
                f"scripts/estimation.py --tune --scenarios {scenario}, or use --noise default"
            )
    return entry


def pre_fault_part(flight):
    """The steps of a flight record before its fault's onset."""
    return flight.head(int(np.count_nonzero(flight.t < flight.onset)))


def training_flights(scenario: str, seeds, episode_time: float, *, pre_fault: bool = False):
    """The filters' model of a row, its flights of ``seeds`` flown with the excitation SAS
    (with ``pre_fault`` only the part before the fault's onset) and each flight's initial
    estimate."""
    from controllers.f15 import ExcitationSAS, fly, initial_estimate

    env = make_env(scenario, episode_time)
    model = make_model(scenario, env)
    suite = env.config["sensors"]
    flights = []
    for seed in seeds:
        flight = fly(env, seed, ExcitationSAS(env.plant, env.trim, suite, dt=env.dt))
        if pre_fault:
            flight = pre_fault_part(flight)
        flights.append(flight)
    return model, flights, [initial_estimate(model, seed) for seed in seeds]


def training_records(scenario: str, seeds, episode_time: float, *, pre_fault: bool = False):
    """The filters' model of a row and one training record per flight of
    :func:`training_flights`: its measurements as the filters read them, its commands and its
    true augmented state."""
    from controllers.filters.tuning import TrainingRecord

    model, flights, starts = training_flights(scenario, seeds, episode_time, pre_fault=pre_fault)
    records = []
    for flight, start in zip(flights, starts, strict=True):
        pairs = zip(flight.observations, flight.fresh, strict=True)
        measurements = np.array([model.measurement(o, f) for o, f in pairs])
        truth = model.truth(flight.states, flight.params)
        records.append(TrainingRecord(flight.commands, measurements, truth, start))
    return model, records


def tune_scenario(scenario: str, seeds, episode_time: float, maxfev: int) -> dict:
    """Tune the process noise of a row on the flights of ``seeds`` (a JSON-ready entry).

    Maximum likelihood of the SR-UKF's innovations over one scale per group of
    :data:`~controllers.f15.estimation.PROCESS_NOISE_GROUPS`, from the model's default noise;
    Nelder-Mead, at most ``maxfev`` evaluations, converged when the simplex spans less than
    0.05 in every log-variance scale and 0.5 in log-likelihood."""
    from controllers.f15.estimation import DEFAULT_PROCESS_STD, PROCESS_NOISE_GROUPS
    from controllers.filters.tuning import tune_process_noise

    model, records = training_records(scenario, seeds, episode_time)
    groups = list(PROCESS_NOISE_GROUPS.values())
    Q0 = np.diag(DEFAULT_PROCESS_STD**2)
    result = tune_process_noise(
        lambda Q: model.make_filter(TUNED_FILTER, Q),
        records,
        Q0,
        groups,
        options={"xatol": 0.05, "fatol": 0.5, "maxfev": maxfev},
    )
    return {
        "likelihood_process_std": np.sqrt(np.diag(result.Q)).tolist(),
        "std_scales": dict(zip(PROCESS_NOISE_GROUPS, result.std_scales.tolist(), strict=True)),
        "training_seeds": list(seeds),
        "episode_time_s": episode_time,
        "filter": TUNED_FILTER,
        "log_likelihood": result.summary.log_likelihood,
        "anis": result.summary.anis,
        "success": result.success,
        "status": result.status,
        "message": result.message,
        "evaluations": result.nfev,
        "failed_evaluations": result.failed_evaluations,
    }


def scale_gain_walk(process_std, factor: float) -> np.ndarray:
    """``process_std`` (20,) with the random walk of the stabilator gains times ``factor``."""
    from controllers.f15.estimation import PROCESS_NOISE_GROUPS

    std = np.array(process_std, dtype=float)
    std[PROCESS_NOISE_GROUPS["k"]] *= factor
    return std


def cap_gain_walk(
    model, flights, starts, process_std, threshold: float, halvings: int = 10
) -> dict:
    """The factor on the random walk of the stabilator gains (the ``k`` block of
    :data:`~controllers.f15.estimation.PROCESS_NOISE_GROUPS` in ``process_std``) that keeps
    the SR-UKF free of false alarms before the fault: the largest f in [1e-3, 1] for which the
    estimated gain of either half stays at or above ``threshold`` over the pre-fault part of
    every one of ``flights`` (filters from ``starts``; a JSON-ready entry).

    The likelihood of the innovations does not see false alarms: where the prior model is
    wrong (the JSBSim truth) it can prefer a gain walk that absorbs the model's error, and the
    estimated gain then wanders below the threshold before any fault. A smaller walk wanders
    less, so the criterion is taken as monotone in f and the boundary is found by ``halvings``
    bisections of log f. f = 1 when the walk already passes (one evaluation)."""
    from controllers.f15 import run_filter
    from controllers.f15.estimation import PROCESS_NOISE_GROUPS

    heads = [pre_fault_part(flight) for flight in flights]
    gains = np.asarray(PROCESS_NOISE_GROUPS["k"])

    def lowest_gain(factor):
        Q = np.diag(scale_gain_walk(process_std, factor) ** 2)
        runs = [
            run_filter(model.make_filter(TUNED_FILTER, Q, x0=start), model, head)
            for head, start in zip(heads, starts, strict=True)
        ]
        return float(min(np.nanmin(run.estimates[:, gains]) for run in runs))

    lowest, evaluations = lowest_gain(1.0), 1
    factor, beyond = 1.0, None  # beyond: the lowest gain at the smallest failing factor tried
    if lowest < threshold:
        passing, failing, beyond = np.log(1e-3), 0.0, lowest
        lowest, evaluations = lowest_gain(np.exp(passing)), 2
        if lowest >= threshold:
            for _ in range(halvings):
                middle = 0.5 * (passing + failing)
                value, evaluations = lowest_gain(np.exp(middle)), evaluations + 1
                if value >= threshold:
                    passing, lowest = middle, value
                else:
                    failing, beyond = middle, value
        factor = float(np.exp(passing))
    success = lowest >= threshold
    return {
        "factor": factor,
        "lowest_gain_pre_fault": lowest,
        "lowest_gain_beyond": beyond,
        "threshold": threshold,
        "evaluations": evaluations,
        "success": bool(success),
        "message": "no pre-fault gain estimate below the threshold"
        if success
        else f"the gain estimate falls below the threshold even at f = {factor:.3g}",
    }


DETECTION_THRESHOLDS = (0.5, 0.6, 0.7, 0.8)
"""Candidate thresholds of the fault detector k̂_left < T (:func:`tune_detection`). They stop
at 0.8: on our own truth the healthy gain's estimate falls to 0.906 before the fault on the
training flights, and a detector needs a margin from the healthy gain that the training
flights do not measure."""


def tune_detection(
    scenario: str,
    seeds,
    episode_time: float,
    process_std,
    thresholds=DETECTION_THRESHOLDS,
) -> dict:
    """The detection threshold of a row and the gain walk that goes with it, chosen on the whole
    flights of ``seeds``, fault included (a JSON-ready entry).

    For each candidate T of ``thresholds`` the gain walk of ``process_std`` is capped against
    pre-fault false alarms at T (:func:`cap_gain_walk`); the SR-UKF with that walk then flies
    every flight and the detection delay is the time from the onset to the first k̂_left < T.
    A lower threshold needs a wider walk to be reached and a higher one a narrower walk to stay
    clear of it, so the delay has no monotone trend to rely on. Chosen: among the candidates
    whose cap succeeds, the fewest missed detections, then the shortest longest delay, then
    the shortest median delay; an exact tie goes to the lower threshold."""
    from controllers.f15 import run_filter
    from controllers.f15.flights import detection_delay

    model, flights, starts = training_flights(scenario, seeds, episode_time)
    candidates = []
    for threshold in thresholds:
        cap = cap_gain_walk(model, flights, starts, process_std, threshold)
        Q = np.diag(scale_gain_walk(process_std, cap["factor"]) ** 2)
        delays = [
            detection_delay(
                run_filter(model.make_filter(TUNED_FILTER, Q, x0=start), model, flight),
                threshold,
            )
            for flight, start in zip(flights, starts, strict=True)
        ]
        found = [d for d in delays if d is not None]
        candidates.append(
            {
                "threshold": threshold,
                "gain_walk_cap": cap,
                "missed": len(delays) - len(found),
                "delay_max_s": max(found) if found else None,
                "delay_median_s": float(np.median(found)) if found else None,
            }
        )

    def rank(candidate):
        longest, median = candidate["delay_max_s"], candidate["delay_median_s"]
        return (
            candidate["missed"],
            np.inf if longest is None else longest,
            np.inf if median is None else median,
            candidate["threshold"],
        )

    eligible = [c for c in candidates if c["gain_walk_cap"]["success"]]
    chosen = min(eligible or candidates, key=rank)
    return {
        "threshold": chosen["threshold"],
        "gain_walk_cap": chosen["gain_walk_cap"],
        "candidates": candidates,
        "training_seeds": list(seeds),
        "success": bool(eligible),
        "message": f"threshold {chosen['threshold']}: longest training delay "
        f"{_fmt(chosen['delay_max_s'])} s, {chosen['missed']} missed"
        if eligible
        else "no candidate threshold keeps the training flights free of false alarms",
    }


def tune_quiet_scale(scenario: str, seeds, episode_time: float, process_std, maxfev: int) -> dict:
    """The quiet regime of a row (a JSON-ready entry): ``process_std`` times the common scale
    that brings the SR-UKF's ANEES of the 10 flight states to 1 over the pre-fault part of the
    flights of ``seeds`` (:func:`~controllers.filters.tuning.tune_process_noise`, NEES
    criterion; Nelder-Mead from 1e-6 on the variance, between e^-40 and e^8)."""
    from controllers.f15.estimation import N_AUGMENTED
    from controllers.f15.flights import NEES_STATES
    from controllers.filters.tuning import tune_process_noise

    model, records = training_records(scenario, seeds, episode_time, pre_fault=True)
    result = tune_process_noise(
        lambda Q: model.make_filter(TUNED_FILTER, Q),
        records,
        np.diag(np.asarray(process_std) ** 2),
        [np.arange(N_AUGMENTED)],
        criterion="nees",
        nees_states=NEES_STATES,
        x0=[-14.0],
        bounds=(-40.0, 8.0),
        options={"xatol": 0.05, "fatol": 1e-4, "maxfev": maxfev},
    )
    return {
        "process_std": np.sqrt(np.diag(result.Q)).tolist(),
        "std_scale": float(result.std_scales[0]),
        "training_seeds": list(seeds),
        "anees": result.summary.anees,
        "success": result.success,
        "status": result.status,
        "message": result.message,
        "evaluations": result.nfev,
    }


def _make_filter(model, kind: str, quiet_std, x0):
    """A filter of the row from the initial estimate ``x0``: on switched noise when
    ``quiet_std`` is given."""
    if quiet_std is None:
        return model.make_filter(kind, x0=x0)
    return model.make_alarmed_filter(kind, quiet_std, x0=x0)


def alarm_summary(filters, records) -> dict:
    """When the fault alarms of switched filters fired: seconds after the onset (median and
    max), runs that alarmed before the onset, and runs that never alarmed."""
    delays, early, silent = [], 0, 0
    for filt, record in zip(filters, records, strict=True):
        if filt.alarm_update is None:
            silent += 1
            continue
        # The alarm's update index counts updates; the record's fresh rows say when they were.
        updated = np.flatnonzero(record.fresh.any(axis=1))
        t_alarm = record.t[updated[filt.alarm_update]]
        if t_alarm < record.onset:
            early += 1
        else:
            delays.append(float(t_alarm - record.onset))
    return {
        "delay_median_s": float(np.median(delays)) if delays else None,
        "delay_max_s": float(np.max(delays)) if delays else None,
        "before_onset": early,
        "never": silent,
    }


def run_scenario(
    scenario: str,
    seeds,
    episode_time: float,
    filterpy_seeds: int,
    filterpy_steps: int | None = None,
    onset=ESTIMATION_ONSET_S,
    process_std=None,
    quiet_std=None,
    detection_threshold: float | None = None,
):
    """Figures of every filter in one scenario, and the runs of the first seed (for plots).

    FilterPy's UKF runs on the first ``filterpy_seeds`` seeds, on their first
    ``filterpy_steps`` steps (all when None), and is compared with our SR-UKF on the same
    noise (the alert noise throughout). ``process_std``: the filters' process noise (default:
    the model's); ``quiet_std``: the quiet regime's, which makes every filter of ours switch
    to ``process_std`` at its fault alarm (None: no switch); ``detection_threshold``: the
    fault detector's threshold on k̂_left (default
    :data:`~controllers.f15.flights.DETECTION_THRESHOLD`)."""
    from controllers.f15 import (
        FILTER_KINDS,
        ExcitationSAS,
        fly,
        initial_estimate,
        run_filter,
        summarise_runs,
    )
    from controllers.f15.flights import DETECTION_THRESHOLD

    if detection_threshold is None:
        detection_threshold = DETECTION_THRESHOLD
    env = make_env(scenario, episode_time, onset)
    suite = env.config["sensors"]
    model = make_model(scenario, env, process_std)
    runs = {kind: [] for kind in FILTER_KINDS}
    runs["filterpy_ukf"] = []
    filters_by_kind = {kind: [] for kind in FILTER_KINDS}
    flights = []
    try:
        import filterpy  # noqa: F401

        has_filterpy = True
    except ImportError:
        has_filterpy = False
    agreement = []
    for i, seed in enumerate(seeds):
        record = fly(env, seed, ExcitationSAS(env.plant, env.trim, suite, dt=env.dt))
        flights.append(record)
        start = initial_estimate(model, seed)
        for kind in FILTER_KINDS:
            filt = _make_filter(model, kind, quiet_std, start)
            runs[kind].append(run_filter(filt, model, record))
            filters_by_kind[kind].append(filt)
        if has_filterpy and i < filterpy_seeds:
            peer_record = record if filterpy_steps is None else record.head(filterpy_steps)
            peer = run_filter(model.make_filterpy(start), model, peer_record, filterpy=True)
            runs["filterpy_ukf"].append(peer)
            same_noise = runs["srukf"][-1]
            if quiet_std is not None:
                plain = model.make_filter("srukf", x0=start)
                same_noise = run_filter(plain, model, peer_record)
            ours = same_noise.estimates[: len(peer_record.t)]
            scale = np.maximum(1.0, np.abs(ours))
            agreement.append(float(np.nanmax(np.abs(peer.estimates - ours) / scale)))
    filters = {kind: summarise_runs(r, detection_threshold) for kind, r in runs.items() if r}
    for kind, kind_runs in runs.items():
        if kind_runs:
            filters[kind]["consistency"] = consistency(kind_runs, flights, model.sizes)
        if quiet_std is not None and kind in filters_by_kind:
            filters[kind]["alarm"] = alarm_summary(filters_by_kind[kind], flights)
    out = {
        "sensors": ESTIMATION_SCENARIOS[SCENARIOS[scenario][0]][1],
        "fault": ESTIMATION_SCENARIOS[SCENARIOS[scenario][0]][0],
        "truth": SCENARIOS[scenario][1],
        "seeds": list(seeds),
        "lost_aircraft": int(sum(f.lost for f in flights)),
        "detection_threshold": detection_threshold,
        "filters": filters,
    }
    out["detection_by_seed"] = detection_by_seed(runs["srukf"], flights, seeds, detection_threshold)
    if agreement:
        fp, sr = filters["filterpy_ukf"]["ms_per_step"], filters["srukf"]["ms_per_step"]
        out["filterpy_vs_srukf"] = {
            "max_relative_difference": max(agreement),
            "slowdown_median": fp["median"] / sr["median"],
        }
    return out, flights[0], {kind: r[0] for kind, r in runs.items() if r}


def detection_by_seed(
    runs, flights, seeds, threshold: float, window_s: float = DETECTION_WINDOW_S
) -> list[dict]:
    """Per seed: the onset, the SR-UKF's detection delay at ``threshold`` (s after the onset;
    None if missed) and the peak of the fault's signature (controllers.f15.fault_signature,
    deg) over the first ``window_s`` after the onset: what the flight let the filter see of
    the fault in the time the detection target allows."""
    from controllers.f15.flights import detection_delay, fault_signature

    rows = []
    for seed, run, record in zip(seeds, runs, flights, strict=True):
        steps = (record.t[:-1] >= record.onset) & (record.t[:-1] < record.onset + window_s)
        signature = fault_signature(record)[steps]
        rows.append(
            {
                "seed": int(seed),
                "onset_s": record.onset,
                "delay_s": detection_delay(run, threshold),
                "signature_peak_deg": float(signature.max() / _DEG) if signature.size else 0.0,
            }
        )
    return rows


def _chi2_band(dof: int) -> list[float]:
    """Two-sided 95 % band of a χ²(dof) / dof variable."""
    return [float(scipy.stats.chi2.ppf(q, dof) / dof) for q in (0.025, 0.975)]


def consistency(runs, flights, sizes) -> dict:
    """ANEES and ANIS per window with their 95 % χ² bands, and the share of steps inside.

    At each step the NEES / n (n = 10 flight states) and, at each update, the NIS / m
    (m measured channels) are averaged over the N runs, each run's window aligned at its
    start and cut to the shortest run (as :func:`~controllers.f15.flights.summarise_runs`
    does). For a consistent filter that average lies in [χ²(0.025), χ²(0.975)] / (N n)
    (resp. N m) at 95 % of the steps. Per window: the time mean of the average (``anees``,
    ``anis``) and the share of steps inside the band (``*_share_in_band``)."""
    from controllers.f15.flights import NEES_STATES, WINDOWS, _window_masks

    n_runs, n_states = len(runs), NEES_STATES.size
    out = {"anees_band": _chi2_band(n_runs * n_states)}
    series = {"anees": [], "anis": []}
    for run, flight in zip(runs, flights, strict=False):  # FilterPy's: the first seeds
        masks = _window_masks(run.t, run.onset)
        # A shortened run (FilterPy's) covers the head of its flight.
        channels = np.repeat(flight.fresh[: len(run.t)], sizes, axis=1).sum(axis=1)
        nis = np.full(len(run.t), np.nan)
        updated = np.flatnonzero(channels > 0)[: len(run.nis)]
        nis[updated] = run.nis
        nees = run.nees / n_states
        series["anees"].append(
            {w: (nees[m][np.isfinite(nees[m])], n_states) for w, m in masks.items()}
        )
        series["anis"].append(
            {
                w: (nis[m][np.isfinite(nis[m])], channels[m][np.isfinite(nis[m])])
                for w, m in masks.items()
            }
        )
    for name, per_run in series.items():
        out[name], out[f"{name}_share_in_band"] = {}, {}
        for window in WINDOWS:
            length = min(len(r[window][0]) for r in per_run)
            if length == 0:
                out[name][window] = out[f"{name}_share_in_band"][window] = None
                continue
            average = np.mean([r[window][0][:length] for r in per_run], axis=0)
            channels = np.asarray(per_run[0][window][1])
            dof = n_runs * (np.full(length, channels) if channels.ndim == 0 else channels[:length])
            low, high = (scipy.stats.chi2.ppf(q, dof) / dof for q in (0.025, 0.975))
            out[name][window] = float(average.mean())
            out[f"{name}_share_in_band"][window] = float(
                np.mean((average >= low) & (average <= high))
            )
    channels = max(int(c.max()) for r in series["anis"] for _, c in r.values() if c.size)
    out["anis_band"] = _chi2_band(n_runs * channels)
    return out


def _fmt(value, digits=3):
    return "-" if value is None else f"{value:.{digits}g}"


def print_table(name: str, result: dict, file=sys.stdout):
    print(
        f"\nScenario {name}: {result['sensors']} sensors, {result['fault']} left stabilator, "
        f"truth plant {TRUTH_LABELS[result['truth']]}, {len(result['seeds'])} seeds "
        f"({result['lost_aircraft']} flights lost)",
        file=file,
    )
    header = (
        f"{'filter':15} {'seeds':>5} {'V rmse':>8} {'a rmse':>8} {'att':>8} {'kL post':>8} "
        f"{'bL post':>8} {'ANEES pre':>9} {'in band':>7} {'ANIS':>6} {'t_det':>6} {'FA':>3} "
        f"{'ms med':>7} {'ms p95':>7} {'fb':>3} {'div':>3}"
    )
    print(header, file=file)
    for kind, f in result["filters"].items():
        r = f["rmse"]
        print(
            f"{FILTER_LABELS[kind]:15} {f['seeds']:5d} {_fmt(r['velocity_fps']['pre_fault']):>8} "
            f"{_fmt(r['alpha_deg']['pre_fault']):>8} {_fmt(r['attitude_deg']['pre_fault']):>8} "
            f"{_fmt(r['k_stabilator_left']['post_fault']):>8} "
            f"{_fmt(r['b_stabilator_left_deg']['post_fault']):>8} "
            f"{_fmt(f['anees']['pre_fault']):>9} {_fmt(f['share_in_band']['pre_fault'], 2):>7} "
            f"{_fmt(f['anis']):>6} {_fmt(f['t_detect_s']['median']):>6} "
            f"{f['false_alarms']:3d} {f['ms_per_step']['median']:7.2f} "
            f"{f['ms_per_step']['p95']:7.2f} {f['fallbacks']:3d} {f['divergences']:3d}",
            file=file,
        )
    band = next(iter(result["filters"].values()))["anees_band"]
    print(
        f"RMSE pre-fault (V ft/s, alpha deg, attitude deg), k and b (deg) of the left stabilator "
        f"post-fault; ANEES 95% band for the srukf seed count [{band[0]:.3f}, {band[1]:.3f}]; "
        f"t_det median s after onset to the first estimated k of the left stabilator below "
        f"{result['detection_threshold']:g}; FA false alarms (k of either half below it "
        "before the onset); fb fallbacks; div divergences.",
        file=file,
    )
    print(
        f"{'consistency':15} {'ANEES pre':>9} {'trans':>6} {'post':>6} {'in band':>7} "
        f"{'trans':>6} {'post':>6} {'ANIS pre':>8} {'trans':>6} {'post':>6} {'in band':>7} "
        f"{'trans':>6} {'post':>6} {'t_det max':>9} {'miss':>4}",
        file=file,
    )
    for kind, f in result["filters"].items():
        c = f["consistency"]
        cells = [
            c[key][window]
            for key in ("anees", "anees_share_in_band", "anis", "anis_share_in_band")
            for window in ("pre_fault", "transient", "post_fault")
        ]
        widths = [9, 6, 6, 7, 6, 6, 8, 6, 6, 7, 6, 6]
        text = " ".join(f"{_fmt(v):>{w}}" for v, w in zip(cells, widths, strict=True))
        print(
            f"{FILTER_LABELS[kind]:15} {text} {_fmt(f['t_detect_s']['max']):>9} "
            f"{f['t_detect_s']['missed']:4d}",
            file=file,
        )
    c = next(iter(result["filters"].values()))["consistency"]
    print(
        f"Time means of the per-step Monte Carlo ANEES (10 flight states) and ANIS (per channel) "
        f"and the share of steps whose average lies in its 95% chi-square band (ANEES "
        f"[{c['anees_band'][0]:.3f}, {c['anees_band'][1]:.3f}], ANIS [{c['anis_band'][0]:.3f}, "
        f"{c['anis_band'][1]:.3f}] for the srukf seed count and all channels); t_det max s "
        f"after onset, miss undetected locks.",
        file=file,
    )
    if "process_noise" in result:
        scales = ", ".join(f"{k} {v:.3g}" for k, v in result["process_noise"]["std_scales"].items())
        print(f"Process noise: {result['process_noise']['label']} ({scales}).", file=file)
    alarms = {kind: f["alarm"] for kind, f in result["filters"].items() if "alarm" in f}
    if alarms:
        cells = "; ".join(
            f"{FILTER_LABELS[kind]} {_fmt(a['delay_median_s'])} / {_fmt(a['delay_max_s'])} s, "
            f"{a['before_onset']} before the onset, {a['never']} never"
            for kind, a in alarms.items()
        )
        print(f"Fault alarm after the onset (median / max): {cells}.", file=file)
    print(detection_summary(result["detection_by_seed"]), file=file)
    if "filterpy_vs_srukf" in result:
        a = result["filterpy_vs_srukf"]
        print(
            f"FilterPy UKF vs our SR-UKF: max relative difference of the estimates "
            f"{a['max_relative_difference']:.2e}, FilterPy {a['slowdown_median']:.1f}x slower "
            "per step (median)",
            file=file,
        )


def detection_summary(rows, slowest: int = 3) -> str:
    """One sentence on the SR-UKF's detections against the fault's signature."""
    window = DETECTION_WINDOW_S

    def delay(row):
        return np.inf if row["delay_s"] is None else row["delay_s"]

    in_time = [r for r in rows if delay(r) <= window]
    late = sorted((r for r in rows if delay(r) > window), key=delay, reverse=True)
    text = (
        f"Detection against the fault's signature |u - (k u + b)| of the left stabilator, "
        f"peak over the first {window:g} s after the onset (SR-UKF): {len(in_time)} of "
        f"{len(rows)} seeds detected within {window:g} s"
    )
    if in_time:
        peaks = [r["signature_peak_deg"] for r in in_time]
        text += f" (their peak signature {min(peaks):.2f}-{max(peaks):.2f} deg)"
    if late:
        cells = ", ".join(
            f"seed {r['seed']} {_fmt(r['delay_s'])} s / {r['signature_peak_deg']:.2f} deg"
            for r in late[:slowest]
        )
        text += f"; later: {cells}"
    return text + "."


def plot_detection(results, path):
    """Detection delay against the peak fault signature, one marker per seed and scenario."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for name, result in results.items():
        rows = result["detection_by_seed"]
        detected = [r for r in rows if r["delay_s"] is not None]
        ax.scatter(
            [r["signature_peak_deg"] for r in detected],
            [r["delay_s"] for r in detected],
            s=18,
            label=f"{name} ({len(rows) - len(detected)} missed)",
        )
    ax.axhline(DETECTION_WINDOW_S, color="k", ls=":", lw=0.8)
    ax.set_xscale("log")
    ax.set_xlabel(f"peak fault signature in the first {DETECTION_WINDOW_S:g} s (deg)")
    ax.set_ylabel("SR-UKF detection delay (s)")
    ax.set_title("Fault detection against what the flight shows of the fault")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot(results, examples, directory):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from controllers.f15 import N_FILTER_STATE

    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    for name, (record, runs) in examples.items():
        run = runs["srukf"]
        fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
        panels = [
            (1, "u error (ft/s)", 1.0),
            (3, "w error (ft/s)", 1.0),
            (5, "pitch error (deg)", 1 / _DEG),
            (8, "q error (deg/s)", 1 / _DEG),
        ]
        for ax, (col, label, scale) in zip(axes.flat[:4], panels, strict=True):
            ax.plot(run.t, run.errors[:, col] * scale, lw=0.8, label="SR-UKF error")
            ax.fill_between(
                run.t, -3 * run.std[:, col] * scale, 3 * run.std[:, col] * scale,
                alpha=0.25, label="±3σ",
            )  # fmt: skip
            ax.axvline(record.onset, color="k", ls=":")
            ax.set_ylabel(label)
        ax_k, ax_b = axes.flat[4], axes.flat[5]
        truth_k, truth_b = record.params[:, 0], record.params[:, 4] / _DEG
        for kind, r in runs.items():
            ax_k.plot(r.t, r.estimates[:, N_FILTER_STATE], lw=0.8, label=FILTER_LABELS[kind])
            ax_b.plot(r.t, r.estimates[:, N_FILTER_STATE + 2] / _DEG, lw=0.8)
        ax_k.plot(record.t, truth_k, "k--", label="truth")
        ax_b.plot(record.t, truth_b, "k--")
        ax_k.set_ylabel("k left stabilator")
        ax_b.set_ylabel("b left stabilator (deg)")
        ax_k.legend(fontsize=7)
        axes.flat[0].legend(fontsize=7)
        for ax in axes[-1]:
            ax.set_xlabel("time (s)")
        fig.suptitle(f"Scenario {name}, seed {results[name]['seeds'][0]}")
        fig.tight_layout()
        fig.savefig(out / f"estimation_{name}_seed.png", dpi=90)
        plt.close(fig)
    groups = ["velocity_fps", "alpha_deg", "attitude_deg", "rates_deg_s"]
    fig, axes = plt.subplots(1, len(results), figsize=(6 * len(results), 4), squeeze=False)
    for ax, (name, result) in zip(axes[0], results.items(), strict=True):
        kinds = list(result["filters"])
        width = 0.8 / len(kinds)
        for j, kind in enumerate(kinds):
            values = [result["filters"][kind]["rmse"][g]["pre_fault"] or 0.0 for g in groups]
            ax.bar(np.arange(len(groups)) + j * width, values, width, label=FILTER_LABELS[kind])
        ax.set_xticks(np.arange(len(groups)) + 0.4 - width / 2, groups, fontsize=8)
        ax.set_title(f"Scenario {name}: pre-fault RMSE")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "estimation_rmse.png", dpi=90)
    plt.close(fig)
    plot_detection(results, out / "estimation_detection.png")


def main(argv=None):
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--seeds", type=positive(int), default=20, help="Monte Carlo runs (%(default)s)"
    )
    parser.add_argument("--first-seed", type=int, default=0, help="seeds are consecutive")
    parser.add_argument(
        "--episode-time", type=positive(float), default=ESTIMATION_TIME_S, help="s (%(default)s)"
    )
    parser.add_argument(
        "--scenarios", nargs="+", default=list(SCENARIOS), choices=sorted(SCENARIOS)
    )
    parser.add_argument(
        "--filterpy-seeds", type=int, default=1, help="seeds FilterPy's UKF runs on (%(default)s)"
    )
    parser.add_argument(
        "--filterpy-steps",
        type=positive(int),
        help="steps of each FilterPy run (default: the episode)",
    )
    parser.add_argument(
        "--onset", nargs=2, type=float, default=ESTIMATION_ONSET_S, help="fault onset range (s)"
    )
    parser.add_argument(
        "--json", nargs="?", const="-", metavar="FILE", help="write JSON (to stdout without FILE)"
    )
    parser.add_argument("--plot", metavar="DIR", help="write PNG figures to DIR")
    parser.add_argument(
        "--tune",
        nargs="?",
        const="all",
        choices=("all", "detection", "quiet"),
        help=f"tune the process noise of the --scenarios (the alert regime's by maximum "
        f"likelihood on the training seeds {TRAINING_SEEDS}; the detection threshold among "
        f"{DETECTION_THRESHOLDS} and its gain walk cap against false alarms, on the whole "
        f"flights {QUIET_SEEDS[0]}-{QUIET_SEEDS[-1]}; the quiet regime's on their pre-fault "
        "part), write it to --noise-file, then stop; 'detection': from the threshold on, "
        "from the likelihood's noise in --noise-file; 'quiet': only the quiet regime's, from "
        "the alert noise in --noise-file",
    )
    parser.add_argument(
        "--tune-evaluations",
        type=positive(int),
        default=150,
        help="objective evaluations of a tuning, each a run over every training flight "
        "(%(default)s)",
    )
    parser.add_argument(
        "--noise",
        choices=("tuned", "switched", "default"),
        default="tuned",
        help="process noise of the filters: --noise-file's alert regime throughout "
        "(%(default)s), its two regimes switched at the fault alarm, or the model's untuned one",
    )
    parser.add_argument("--noise-file", type=Path, default=PROCESS_NOISE_FILE, help="JSON")
    parser.add_argument(
        "--page",
        type=Path,
        default=None,
        help="also write the tables as a results page with its provenance, e.g. "
        "docs/results/estimation.md",
    )
    args = parser.parse_args(argv)
    pin_single_thread()
    if args.tune:
        entries = json.loads(args.noise_file.read_text()) if args.noise_file.exists() else {}
        for name in args.scenarios:
            if args.tune == "all":
                entries[name] = tune_scenario(
                    name, TRAINING_SEEDS, args.episode_time, args.tune_evaluations
                )
            elif name not in entries:
                parser.error(f"--tune {args.tune}: no tuned noise for {name} in {args.noise_file}")
            if args.tune in ("all", "detection"):
                likelihood_std = entries[name]["likelihood_process_std"]
                detection = tune_detection(name, QUIET_SEEDS, args.episode_time, likelihood_std)
                if not detection["success"]:
                    print(f"warning: {name}: {detection['message']}", file=sys.stderr)
                cap = detection["gain_walk_cap"]
                entries[name].update(
                    detection=detection,
                    gain_walk_cap={**cap, "training_seeds": detection["training_seeds"]},
                    process_std=scale_gain_walk(likelihood_std, cap["factor"]).tolist(),
                )
            entries[name]["quiet"] = tune_quiet_scale(
                name,
                QUIET_SEEDS,
                args.episode_time,
                entries[name]["process_std"],
                args.tune_evaluations,
            )
            print(f"{name}: {json.dumps(entries[name])}")
            # Written after each row: a long tuning keeps what it has done.
            args.noise_file.write_text(json.dumps(entries, indent=1) + "\n")
        return
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    if set(seeds) & (set(TRAINING_SEEDS) | set(QUIET_SEEDS)):
        parser.error(
            f"the evaluation seeds must not meet the training seeds {QUIET_SEEDS[0]}-"
            f"{QUIET_SEEDS[-1]}"
        )
    results, examples = {}, {}
    for name in args.scenarios:
        jsbsim_truth = SCENARIOS[name][1] == "jsbsim"
        process_std = quiet_std = threshold = None
        if args.noise in ("switched", "tuned"):
            entry = load_tuned_row(name, args.noise_file, quiet=args.noise == "switched")
            process_std = np.array(entry["process_std"])
            threshold = entry.get("detection", {}).get("threshold")
        if args.noise == "switched":
            quiet_std = np.array(entry["quiet"]["process_std"])
        result, record, runs = run_scenario(
            name,
            seeds,
            args.episode_time,
            0 if jsbsim_truth else min(args.filterpy_seeds, args.seeds),
            args.filterpy_steps,
            args.onset,
            process_std,
            quiet_std,
            threshold,
        )
        if process_std is not None:
            label = f"tuned by maximum likelihood on seeds {entry['training_seeds']}"
            cap = entry.get("gain_walk_cap", {"factor": 1.0})
            if cap["factor"] < 1.0:
                seeds_c = cap["training_seeds"]
                label += (
                    f", the gain walk then times {cap['factor']:.3g} (no pre-fault k below "
                    f"{cap['threshold']} on seeds {seeds_c[0]}-{seeds_c[-1]})"
                )
            if "detection" in entry:
                detection = entry["detection"]
                seeds_d = detection["training_seeds"]
                tried = ", ".join(
                    f"{c['threshold']:g}: {_fmt(c['delay_max_s'])} s"
                    for c in detection["candidates"]
                )
                label += (
                    f"; detection threshold {detection['threshold']:g}, the shortest longest "
                    f"delay on seeds {seeds_d[0]}-{seeds_d[-1]} ({tried})"
                )
            if quiet_std is not None:
                quiet = entry["quiet"]
                seeds_q = quiet["training_seeds"]
                label = (
                    f"until the fault alarm, {quiet['std_scale']:.3g} x the alert regime's "
                    f"(ANEES 1 before the fault on seeds {seeds_q[0]}-{seeds_q[-1]}); after "
                    f"it, the alert regime's, {label}"
                )
            result["process_noise"] = {"label": label, **entry}
        else:
            from controllers.f15.estimation import PROCESS_NOISE_GROUPS

            result["process_noise"] = {
                "label": "the model's default",
                "std_scales": dict.fromkeys(PROCESS_NOISE_GROUPS, 1.0),
            }
        results[name], examples[name] = result, (record, runs)
    document = {"scenarios": results}
    table_out = sys.stderr if args.json == "-" else sys.stdout
    for name, result in results.items():
        print_table(name, result, file=table_out)
    if args.json == "-":
        print(json.dumps(document, indent=1))
    elif args.json:
        Path(args.json).write_text(json.dumps(document, indent=1))
    if args.plot:
        plot(results, examples, args.plot)
    if args.page is not None:
        from agents.benchmark.pages import command_line, figure_links, write_page

        tables = io.StringIO()
        for name, result in results.items():
            print_table(name, result, file=tables)
        write_page(
            args.page,
            "F-15 fault estimation: SR-UKF, UKF, EKF and FilterPy",
            f"```text\n{tables.getvalue().strip()}\n```" + figure_links(args.plot, args.page),
            command_line(__file__, argv),
        )


if __name__ == "__main__":
    main()
