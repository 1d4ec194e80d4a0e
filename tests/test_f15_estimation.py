"""F-15 fault estimation: coordinates, the filters on the aircraft model, metrics, the script."""

import json

import numpy as np
import pytest
import scipy.stats
from script_loading import load_script

from controllers.f15 import (
    N_AUGMENTED,
    N_FILTER_STATE,
    ExcitationSAS,
    F15EstimationModel,
    FilterRun,
    detection_delay,
    fault_signature,
    fly,
    run_filter,
    summarise_runs,
    to_filter_state,
    to_plant_state,
)
from controllers.f15.estimation import DEFAULT_PROCESS_STD, PROCESS_NOISE_GROUPS
from controllers.numdiff import jacobian
from tether_env.envs.f15_fault import F15FaultEnv
from tether_env.physics.f15 import (
    STATE_NAMES,
    euler_from_quaternion,
    euler_from_quaternion_analytic,
    quaternion_from_euler,
)

_DEG = np.pi / 180.0


@pytest.fixture(scope="module")
def flight():
    """1.6 s of scenario A with the fault at 0.6 s, flown with the excitation SAS."""
    env = F15FaultEnv(
        episode_time=1.6, faults=[{"kind": "locked", "target": "stabilator_left", "onset": 0.6}]
    )
    suite = env.config["sensors"]
    model = F15EstimationModel(env.plant, suite, env.trim, dt=env.dt)
    record = fly(env, 3, ExcitationSAS(env.plant, env.trim, suite, dt=env.dt))
    return model, record


def test_euler_coordinates_round_trip_and_agree_with_the_plant():
    rng = np.random.default_rng(0)
    angles = rng.uniform([-1.2, -1.2, -3.0], [1.2, 1.2, 3.0], size=(50, 3))
    quat = quaternion_from_euler(*angles.T)
    ours = np.column_stack(euler_from_quaternion_analytic(quat))
    np.testing.assert_allclose(ours, angles, atol=1e-12)
    np.testing.assert_allclose(ours, np.column_stack(euler_from_quaternion(quat)), atol=1e-12)
    x = np.zeros((50, 19))
    x[:, 2:6] = rng.normal(size=(50, 4))
    x[:, 6:10] = quat
    x[:, 10:19] = rng.normal(size=(50, 9))
    back = to_plant_state(to_filter_state(x))
    np.testing.assert_allclose(back[:, 2:], x[:, 2:], atol=1e-12)


def test_euler_conversion_is_complex_step_exact_even_off_the_unit_sphere():
    """The complex step must see the normalisation: compare with central differences."""
    quat = 1.3 * quaternion_from_euler(0.3, -0.2, 0.5)[None]

    def fun(q):
        return np.column_stack(euler_from_quaternion_analytic(q))

    complex_step = jacobian(fun, quat, method="complex")
    central = jacobian(fun, quat, method="central")
    np.testing.assert_allclose(complex_step, central, atol=1e-8)


def test_filterpy_ukf_equals_square_root_filter_on_the_aircraft(flight):
    pytest.importorskip("filterpy")
    model, record = flight
    head = record.head(12)
    ours = run_filter(model.make_filter("srukf"), model, head)
    peer = run_filter(model.make_filterpy(), model, head, filterpy=True)
    assert not ours.diverged and not peer.diverged
    scale = np.maximum(1.0, np.abs(ours.estimates))
    assert np.max(np.abs(peer.estimates - ours.estimates) / scale) < 1e-9
    np.testing.assert_allclose(peer.nis, ours.nis, rtol=1e-7)


def test_ekf_and_square_root_filters_track_the_lock(flight):
    model, record = flight
    runs = {kind: run_filter(model.make_filter(kind), model, record) for kind in ("srukf", "ekf")}
    for run in runs.values():
        assert not run.diverged
        after = record.t > record.onset + 0.6
        assert np.all(run.estimates[after, N_FILTER_STATE] < 0.5)  # k of the left stabilator
        assert np.all(run.estimates[record.t < record.onset, N_FILTER_STATE] > 0.5)
        velocity_error = np.linalg.norm(run.errors[:, 1:4], axis=1)
        assert velocity_error.max() < 2.0
    assert runs["srukf"].fallbacks == 0


def test_an_alarmed_filter_is_quiet_before_the_lock_and_follows_it(flight):
    """On the quiet noise (the default's x 1e-3) the filter's χ² test stays silent before the
    lock and fires within 0.2 s of it; from there it follows the lock like the plain filter."""
    model, record = flight
    filt = model.make_alarmed_filter("srukf", 1e-3 * DEFAULT_PROCESS_STD)
    np.testing.assert_allclose(filt.Q, np.diag((1e-3 * DEFAULT_PROCESS_STD) ** 2))
    run = run_filter(filt, model, record)
    assert not run.diverged and run.fallbacks == 0
    assert filt.alarmed
    t_alarm = record.t[np.flatnonzero(record.fresh.any(axis=1))[filt.alarm_update]]
    assert record.onset <= t_alarm <= record.onset + 0.2
    np.testing.assert_allclose(filt.Q, model.augmented.Q)
    after = record.t > record.onset + 0.6
    assert np.all(run.estimates[after, N_FILTER_STATE] < 0.5)
    with pytest.raises(ValueError, match="quiet_process_std"):
        model.make_alarmed_filter("srukf", DEFAULT_PROCESS_STD[:5])


def _synthetic_run(rng, steps=600, onset=4.0, dt=0.02, detect_at=None, std=None):
    t = np.arange(steps) * dt
    std = np.full(N_AUGMENTED, 0.1) if std is None else std
    errors = rng.normal(size=(steps, N_AUGMENTED)) * std
    estimates = np.zeros((steps, N_AUGMENTED))
    estimates[:, 1] = 700.0
    estimates[:, N_FILTER_STATE : N_FILTER_STATE + 2] = 1.0
    if detect_at is not None:
        estimates[t >= detect_at, N_FILTER_STATE] = 0.1
    nees = np.sum((errors[:, :10] / std[:10]) ** 2, axis=1)
    return FilterRun(t, onset, estimates + errors, errors, nees, std, nis=[1.0], step_ms=[1.0])


def test_summary_of_a_consistent_filter_against_closed_forms():
    rng = np.random.default_rng(1)
    runs = [_synthetic_run(rng, detect_at=4.5) for _ in range(20)]
    summary = summarise_runs(runs)
    # RMSE of N(0, 0.1^2) errors over the group's components and steps.
    pre = np.concatenate([r.errors[r.t < 4.0][:, 1:4].ravel() for r in runs])
    assert summary["rmse"]["velocity_fps"]["pre_fault"] == pytest.approx(np.sqrt(np.mean(pre**2)))
    assert summary["rmse"]["velocity_fps"]["pre_fault"] == pytest.approx(0.1, rel=0.05)
    dof = 20 * 10
    assert summary["anees_band"] == pytest.approx(
        [scipy.stats.chi2.ppf(0.025, dof) / dof, scipy.stats.chi2.ppf(0.975, dof) / dof]
    )
    for window in ("pre_fault", "transient", "post_fault"):
        assert summary["anees"][window] == pytest.approx(1.0, abs=0.05)
        assert summary["share_in_band"][window] == 1.0
    assert summary["t_detect_s"]["median"] == pytest.approx(0.5, abs=1e-9)
    assert summary["t_detect_s"]["missed"] == 0 and summary["false_alarms"] == 0


def test_summary_counts_false_alarms_misses_and_overconfidence():
    rng = np.random.default_rng(2)
    runs = [_synthetic_run(rng, detect_at=2.0), _synthetic_run(rng)]
    for run in runs:
        run.nees = 4.0 * run.nees  # covariance 4x too small
    summary = summarise_runs(runs)
    assert summary["false_alarms"] == 1
    assert summary["t_detect_s"]["missed"] == 1
    assert summary["anees"]["pre_fault"] == pytest.approx(4.0, rel=0.1)
    assert summary["share_in_band"]["pre_fault"] == 0.0


def test_fault_signature_is_the_command_distance_from_where_the_plant_holds_the_lock(flight):
    """Against the plant: after the lock its left stabilator stays where it stuck, and the
    signature is the command's distance from that deflection; before the onset it is 0."""
    _, record = flight
    signature = fault_signature(record)
    surface = record.states[:, STATE_NAMES.index("stabilator_left_rad")]
    before = record.t[:-1] < record.onset
    assert before.any() and not before.all()
    np.testing.assert_array_equal(signature[before], 0.0)
    locked_at = surface[np.flatnonzero(~before)[0]]
    np.testing.assert_allclose(surface[1:][~before], locked_at, atol=1e-9)
    np.testing.assert_allclose(
        signature[~before], np.abs(record.commands[~before, 0] - locked_at), atol=1e-9
    )
    # The doublets move the command away from the lock within the flight.
    assert signature.max() > 0.5 * _DEG


@pytest.mark.slow
@pytest.mark.parametrize("noise", ["tuned", "switched"])
def test_estimation_script_figures_on_one_seed(tmp_path, noise):
    out = tmp_path / "estimation.json"
    load_script("estimation.py").main(
        ["--seeds", "1", "--episode-time", "2.6", "--onset", "1.2", "1.2",
         "--filterpy-steps", "8", "--scenarios", "A", "B", "--json", str(out),
         "--noise", noise],
    )  # fmt: skip
    document = json.loads(out.read_text())
    assert set(document["scenarios"]) == {"A", "B"}
    keys = {
        "rmse", "anees", "anees_band", "share_in_band", "t_detect_s", "false_alarms",
        "ms_per_step", "fallbacks", "divergences",
    }  # fmt: skip
    for name, scenario in document["scenarios"].items():
        filters = scenario["filters"]
        expected = {"srukf", "srukf_small_alpha", "ekf", "ukf"}
        if "filterpy_ukf" in filters:
            expected.add("filterpy_ukf")
            assert scenario["filterpy_vs_srukf"]["max_relative_difference"] < 1e-9
            assert scenario["filterpy_vs_srukf"]["slowdown_median"] > 3.0
        assert set(filters) == expected
        for kind, entry in filters.items():
            assert keys <= set(entry), (name, kind)
            assert set(entry["ms_per_step"]) == {"median", "p95"}
            assert {"velocity_fps", "alpha_deg", "k_stabilator_left"} <= set(entry["rmse"])
            assert entry["divergences"] == 0
        sr = filters["srukf"]
        assert sr["fallbacks"] == 0
        assert sr["false_alarms"] == 0
        # The tuned fault-parameter noise (about half the default's in both rows) trades
        # detection time for consistency: 1.4 s in B on this short flight.
        assert sr["t_detect_s"]["missed"] == 0 and sr["t_detect_s"]["median"] < 1.5
        if noise == "switched":
            # The filters switch from the quiet to the alert noise at the fault, not before.
            assert sr["alarm"]["before_onset"] == 0 and sr["alarm"]["never"] == 0
        else:
            assert "alarm" not in sr
        consistency = sr["consistency"]
        assert {"anees", "anees_share_in_band", "anis", "anis_share_in_band"} <= set(consistency)
        assert 0.0 <= consistency["anees_share_in_band"]["pre_fault"] <= 1.0
        low, high = consistency["anees_band"]
        assert low < 1.0 < high
        assert scenario["process_noise"]["training_seeds"] == [1000, 1001]
        (row,) = scenario["detection_by_seed"]
        assert row["seed"] == 0 and row["onset_s"] == pytest.approx(1.2)
        assert row["delay_s"] == pytest.approx(sr["t_detect_s"]["median"])
        # B's hard-over holds the surface at +5 deg, degrees from any command near the trim.
        if name == "B":
            assert row["signature_peak_deg"] > 2.0
        assert sr["rmse"]["velocity_fps"]["pre_fault"] < 0.5


def test_process_noise_argument_sets_q_and_is_checked(flight):
    model, _ = flight
    env = F15FaultEnv(episode_time=0.1)
    std = 2.0 * DEFAULT_PROCESS_STD
    scaled = F15EstimationModel(env.plant, env.config["sensors"], env.trim, process_std=std)
    np.testing.assert_allclose(np.diag(scaled.augmented.Q), std**2)
    np.testing.assert_allclose(scaled.augmented.Q, 4.0 * model.augmented.Q)
    Q = np.diag(np.arange(1.0, N_AUGMENTED + 1.0)) * 1e-8
    np.testing.assert_allclose(model.make_filter("ekf", Q).Q, Q)
    with pytest.raises(ValueError, match="process_std"):
        F15EstimationModel(env.plant, env.config["sensors"], env.trim, process_std=std[:-1])


@pytest.fixture(scope="module")
def starts():
    """The model of scenario A's environment and 2000 of its drawn start states."""
    env = F15FaultEnv(episode_time=0.1)
    model = F15EstimationModel(env.plant, env.config["sensors"], env.trim)
    return model, np.array([env.reset(seed=seed)[1]["state"] for seed in range(2000)])


def test_prior_is_the_environments_start_distribution(starts):
    """The flight-state block of P0 against the covariance of 2000 drawn starts: within the
    Monte Carlo error where the start is perturbed (u and w move together along the trim
    velocity), and no smaller than the spread where it is exact."""
    model, starts = starts
    deviations = to_filter_state(starts) - model.augmented.x0[:N_FILTER_STATE]
    sample = np.cov(deviations.T)
    P0 = model.augmented.P0[:N_FILTER_STATE, :N_FILTER_STATE]
    perturbed = [1, 3, 4, 5, 7, 8, 9]  # u, w, roll, pitch, rates
    # The variance of a sample variance of a uniform variable: (9/5 - 1) σ⁴ / N, so 5 of its
    # standard errors are 0.1 σ² at N = 2000.
    np.testing.assert_allclose(np.diag(sample)[perturbed], np.diag(P0)[perturbed], rtol=0.1)
    # The truth's u and w are perfectly correlated; the prior's 0.01 ft/s across the trim
    # velocity (which keeps it positive definite) leaves 0.996.
    correlation = sample[1, 3] / np.sqrt(sample[1, 1] * sample[3, 3])
    assert correlation == pytest.approx(1.0, abs=1e-9)
    assert P0[1, 3] / np.sqrt(P0[1, 1] * P0[3, 3]) > 0.99
    exact = [0, 2, 6]  # altitude, v, heading
    assert np.all(np.diag(sample)[exact] <= np.diag(P0)[exact])


def test_drawn_initial_estimates_give_the_initial_error_the_prior_covariance(starts):
    """Over 2000 starts, the NEES of the 10 flight states at the start has mean n = 10 when
    each estimate is drawn (the error is then distributed with covariance P0), and 6 from the
    trim (the start perturbs 6 directions). Its variance is at most 2 per state, so 5 standard
    errors of the mean are 0.4."""
    from controllers.f15.flights import NEES_STATES

    model, starts = starts
    rng = np.random.default_rng(7)
    drawn = np.array([model.draw_initial_estimate(rng) for _ in starts])
    P = model.augmented.P0[np.ix_(NEES_STATES, NEES_STATES)]

    def mean_nees(estimates):
        errors = (to_filter_state(starts) - estimates[:, :N_FILTER_STATE])[:, NEES_STATES]
        return np.mean(np.einsum("ki,ij,kj->k", errors, np.linalg.inv(P), errors))

    assert mean_nees(drawn) == pytest.approx(NEES_STATES.size, abs=0.4)
    assert mean_nees(np.tile(model.augmented.x0, (len(starts), 1))) == pytest.approx(6.0, abs=0.4)
    # The fault parameters are drawn from their prior too (the truth starts on the nominal).
    parameters = drawn[:, N_FILTER_STATE:] - model.augmented.x0[N_FILTER_STATE:]
    np.testing.assert_allclose(
        np.var(parameters, axis=0), np.diag(model.augmented.P0)[N_FILTER_STATE:], rtol=0.2
    )


def test_substeps_integrate_as_the_truth_plant(flight):
    """``substeps=env.physics_substeps`` (2) predicts with two RK4 steps of dt / 2: the
    environment's own step."""
    model, record = flight
    env = F15FaultEnv(episode_time=0.1)
    assert env.physics_substeps == 2
    fine = F15EstimationModel(
        env.plant, env.config["sensors"], env.trim, substeps=env.physics_substeps
    )
    x, u = record.states[5], record.commands[5]
    p = env.plant.nominal_parameters
    expected = env.plant.step(env.plant.step(x, u, p, 0.01), u, p, 0.01)
    Z = model.truth(x[None], p[None])
    np.testing.assert_allclose(
        fine.augmented.fx(Z, u)[0, :N_FILTER_STATE],
        to_filter_state(expected)[0],
        rtol=1e-12,
        atol=1e-12,
    )
    assert not np.allclose(model.augmented.fx(Z, u), fine.augmented.fx(Z, u), rtol=1e-12, atol=0)
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="substeps"):
            F15EstimationModel(env.plant, env.config["sensors"], env.trim, substeps=bad)


def test_filters_start_from_the_initial_estimate_they_are_given(flight):
    model, _ = flight
    start = model.draw_initial_estimate(np.random.default_rng(0))
    quiet = 1e-3 * DEFAULT_PROCESS_STD
    for filt in (
        model.make_filter("ekf", x0=start),
        model.make_alarmed_filter("srukf", quiet, x0=start),
    ):
        np.testing.assert_array_equal(filt.x, start)
    np.testing.assert_array_equal(model.make_filter("ukf").x, model.augmented.x0)


@pytest.mark.slow
def test_shipped_process_noise_is_what_its_tuning_found():
    """Row A of the shipped file: the stored log-likelihood is reproduced on the training
    flights, and moving any group's log-variance scale by ±0.5 does not raise it by more than
    the tuning's tolerance (0.5): the stored values are the likelihood's maximum."""
    from controllers.filters.tuning import innovation_summary, scaled_covariance

    script = load_script("estimation.py")
    entry = json.loads(script.PROCESS_NOISE_FILE.read_text())["A"]
    assert entry["training_seeds"] == list(script.TRAINING_SEEDS)
    model, records = script.training_records("A", entry["training_seeds"], entry["episode_time_s"])
    Q = np.diag(np.asarray(entry["likelihood_process_std"]) ** 2)

    def log_likelihood(Q):
        return sum(
            innovation_summary(model.make_filter(entry["filter"], Q), r).log_likelihood
            for r in records
        )

    best = log_likelihood(Q)
    assert best == pytest.approx(entry["log_likelihood"], rel=1e-9)
    groups = list(PROCESS_NOISE_GROUPS.values())
    for g in range(len(groups)):
        for step in (-0.5, 0.5):
            theta = np.zeros(len(groups))
            theta[g] = step
            assert log_likelihood(scaled_covariance(Q, groups, theta)) < best + 0.5, (g, step)


def test_shipped_quiet_noise_brings_the_pre_fault_anees_to_one():
    """Row A's quiet regime: the stored ANEES of the 10 flight states over the pre-fault part
    of the 30 training flights is reproduced at the stored noise, and it is 1 (the NEES
    criterion's root, to its tolerance); the alert noise there is conservative."""
    from controllers.f15.flights import NEES_STATES
    from controllers.filters.tuning import innovation_summary

    script = load_script("estimation.py")
    entry = json.loads(script.PROCESS_NOISE_FILE.read_text())["A"]
    quiet = entry["quiet"]
    assert quiet["training_seeds"] == list(script.QUIET_SEEDS) and quiet["success"]
    model, records = script.training_records(
        "A", quiet["training_seeds"], entry["episode_time_s"], pre_fault=True
    )

    def anees(std):
        Q = np.diag(np.asarray(std) ** 2)
        total = [innovation_summary(model.make_filter("srukf", Q), r, NEES_STATES) for r in records]
        return sum(total[1:], total[0]).anees

    assert anees(quiet["process_std"]) == pytest.approx(quiet["anees"], rel=1e-9)
    assert quiet["anees"] == pytest.approx(1.0, abs=0.02)
    assert anees(entry["process_std"]) < 0.8


def test_gain_walk_cap_is_the_boundary_of_the_pre_fault_false_alarms():
    """With a gain walk that makes k̂ fall below the detection threshold before the fault, the
    cap returns a factor at which every training flight's pre-fault k̂ stays above it, a
    failing factor just beyond (the bisection's bracket), and the lowest k̂ at the factor
    reproduced by a second run; a walk that already passes is kept (factor 1)."""
    from controllers.f15 import initial_estimate, run_filter
    from controllers.f15.flights import DETECTION_THRESHOLD

    script = load_script("estimation.py")
    seeds, episode_time = (1000, 1001), 12.0
    gains = PROCESS_NOISE_GROUPS["k"]
    wide = DEFAULT_PROCESS_STD.copy()
    wide[gains] *= 30.0
    model, flights, starts = script.training_flights("A", seeds, episode_time)
    cap = script.cap_gain_walk(model, flights, starts, wide, DETECTION_THRESHOLD, halvings=5)
    assert cap["success"] and cap["evaluations"] == 7
    assert cap["lowest_gain_pre_fault"] >= DETECTION_THRESHOLD > cap["lowest_gain_beyond"]
    assert 1e-3 < cap["factor"] < 1.0
    _, heads, _ = script.training_flights("A", seeds, episode_time, pre_fault=True)
    Q = np.diag(script.scale_gain_walk(wide, cap["factor"]) ** 2)
    lowest = min(
        np.nanmin(
            run_filter(
                model.make_filter("srukf", Q, x0=initial_estimate(model, s)), model, f
            ).estimates[:, gains]
        )
        for s, f in zip(seeds, heads, strict=True)
    )
    assert lowest == cap["lowest_gain_pre_fault"]
    kept = script.cap_gain_walk(model, flights, starts, DEFAULT_PROCESS_STD, DETECTION_THRESHOLD)
    assert kept["factor"] == 1.0 and kept["evaluations"] == 1 and kept["lowest_gain_beyond"] is None


def test_detection_delay_is_where_the_gain_estimate_crosses_the_threshold():
    """k̂_left ramps from 1 at the onset to 0 one second later: the first estimate below a
    threshold T comes (1 - T) s after the onset, to one step; a dip of the right half's k̂ to
    0.7 before the onset is a false alarm only for thresholds above it."""
    rng = np.random.default_rng(3)
    run = _synthetic_run(rng, std=np.full(N_AUGMENTED, 1e-6))
    after = run.t - run.onset
    run.estimates[:, N_FILTER_STATE] = np.clip(1.0 - np.maximum(after, 0.0), 0.0, 1.0)
    run.estimates[run.t < 1.0, N_FILTER_STATE + 1] = 0.7
    for threshold, false_alarms in ((0.5, 0), (0.8, 1)):
        # The first step strictly below T, at most one step (0.02 s) past the crossing.
        assert 1.0 - threshold < detection_delay(run, threshold) <= 1.0 - threshold + 0.02 + 1e-9
        summary = summarise_runs([run], threshold)
        assert summary["false_alarms"] == false_alarms
        assert summary["detection_threshold"] == threshold
        assert summary["t_detect_s"]["max"] == detection_delay(run, threshold)
    for bad in (0.0, 1.0, float("nan")):
        with pytest.raises(ValueError, match="detection threshold"):
            summarise_runs([run], bad)


def test_detection_tuning_picks_the_fastest_threshold_free_of_false_alarms():
    """On two training flights with a gain walk wide enough to false-alarm at every candidate:
    each candidate's cap keeps the pre-fault k̂ at or above its threshold, its delays are the
    first crossings of a filter run with the capped walk, and the chosen threshold has the
    shortest longest delay among the candidates that detect every fault."""
    from controllers.f15 import initial_estimate, run_filter

    script = load_script("estimation.py")
    seeds, episode_time, thresholds = (1000, 1001), 12.0, (0.5, 0.8)
    wide = DEFAULT_PROCESS_STD.copy()
    wide[PROCESS_NOISE_GROUPS["k"]] *= 30.0
    tuned = script.tune_detection("A", seeds, episode_time, wide, thresholds)
    assert tuned["success"] and [c["threshold"] for c in tuned["candidates"]] == list(thresholds)
    model, flights, _ = script.training_flights("A", seeds, episode_time)
    for candidate in tuned["candidates"]:
        cap = candidate["gain_walk_cap"]
        assert cap["success"] and cap["lowest_gain_pre_fault"] >= candidate["threshold"]
        Q = np.diag(script.scale_gain_walk(wide, cap["factor"]) ** 2)
        delays = []
        for seed, flight in zip(seeds, flights, strict=True):
            run = run_filter(
                model.make_filter("srukf", Q, x0=initial_estimate(model, seed)), model, flight
            )
            k_hat = run.estimates[:, N_FILTER_STATE]
            crossed = np.flatnonzero((run.t >= run.onset) & (k_hat < candidate["threshold"]))
            delays.append(run.t[crossed[0]] - run.onset)
        assert candidate["missed"] == 0
        assert candidate["delay_max_s"] == pytest.approx(max(delays), abs=1e-12)
    fastest = min(tuned["candidates"], key=lambda c: c["delay_max_s"])
    assert tuned["threshold"] == fastest["threshold"]
    assert tuned["gain_walk_cap"] == fastest["gain_walk_cap"]


def test_a_row_without_tuned_noise_is_named_in_the_error(tmp_path):
    """The evaluation reads a row's tuned entry once; a row without the regime it asks for is
    refused with a message that says how to tune it."""
    script = load_script("estimation.py")
    noise = tmp_path / "noise.json"
    noise.write_text(json.dumps({"A": {"process_std": [1.0] * 20}}))
    assert script.load_tuned_row("A", noise)["process_std"] == [1.0] * 20
    with pytest.raises(ValueError, match="no tuned quiet process noise for 'A'"):
        script.load_tuned_row("A", noise, quiet=True)
    with pytest.raises(ValueError, match="no tuned alert process noise for 'B'.*--tune"):
        script.load_tuned_row("B", noise)
    with pytest.raises(ValueError, match="no tuned alert process noise"):
        script.load_tuned_row("A", tmp_path / "missing.json")
