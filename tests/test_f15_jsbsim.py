"""The F-15-like plant against JSBSim's own f15 (the model our tables come from), and JSBSim's
f15 as the truth plant of the environment (:mod:`tether_env.envs.f15_jsbsim`).

Modes are identified from JSBSim's free response after a small doublet with the eigensystem
realisation algorithm (ERA): a block Hankel matrix of the sampled outputs, truncated SVD, and
the eigenvalues of the realised state matrix mapped to continuous time. JSBSim integrates the
rotational rates with rectangular Euler by default, which at its 120 Hz removes ~12 % of the
Dutch-roll damping (0.092 against 0.103 at 960 Hz); these tests switch all four JSBSim
integrators to Adams-Bashforth 3 so that the comparison is between the models, not the
integrators.
"""

import json

import numpy as np
import pytest
from script_loading import load_script

from controllers.f15 import linearise
from tether_env.envs.f15_fault import F15FaultEnv
from tether_env.envs.f15_jsbsim import (
    ADAMS_BASHFORTH_3,
    JSBSimF15,
    JSBSimF15FaultEnv,
    load_f15,
    measurement_truth,
    plant_state,
    trim_level,
)
from tether_env.physics.atmosphere import isa
from tether_env.physics.f15 import (
    F15Params,
    F15Plant,
    euler_from_quaternion,
    flight_modes,
    quaternion_from_euler,
)

jsbsim = pytest.importorskip("jsbsim")

ALTITUDE_FT, CAS_KT = 20_000.0, 350.0
ENV_AIRSPEED_FPS = 780.0  # the environment's flight condition (true airspeed)
_DEG = np.pi / 180.0


def _jsbsim_trimmed(integrator=ADAMS_BASHFORTH_3):
    return trim_level(load_f15(integrator=integrator), ALTITUDE_FT, calibrated_airspeed_kt=CAS_KT)


def era_eigenvalues(y, dt, order):
    """Continuous-time eigenvalues of a free response y (N, m) by ERA."""
    y = np.asarray(y)
    rows = (len(y) - 1) // 2
    h0 = np.hstack([y[i : i + rows].reshape(-1, 1) for i in range(rows)])
    h1 = np.hstack([y[i + 1 : i + 1 + rows].reshape(-1, 1) for i in range(rows)])
    u, s, vt = np.linalg.svd(h0, full_matrices=False)
    u, s, vt = u[:, :order], s[:order], vt[:order]
    root = np.diag(1.0 / np.sqrt(s))
    realised = root @ u.T @ h1 @ vt.T @ root
    return np.log(np.linalg.eigvals(realised).astype(complex)) / dt


def _mode_near(eigenvalues, frequency):
    upper = eigenvalues[eigenvalues.imag > 0]
    value = upper[np.argmin(np.abs(np.abs(upper) - frequency))]
    return abs(value), -value.real / abs(value)


def _doublet(t, amplitude):
    return amplitude if t < 0.5 else (-amplitude if t < 1.0 else 0.0)


def _jsbsim_response(channel, amplitude, outputs, duration):
    fdm = _jsbsim_trimmed()
    dt = fdm.get_delta_t()
    times, values = [], []
    for k in range(int(round(duration / dt))):
        fdm[channel] = _doublet(k * dt, amplitude)
        fdm.run()
        times.append(fdm["simulation/sim-time-sec"])
        values.append([fdm[name] for name in outputs])
    return np.array(times), np.array(values), dt


def _plant_response(plant, trim, surfaces, amplitude, duration, dt, lateral):
    x = trim.x.copy()
    times, values = [], []
    for k in range(int(round(duration / dt))):
        u = trim.u.copy()
        u[surfaces] += _doublet(k * dt, amplitude)
        x = plant.step(x, u, dt=dt)
        out = plant.outputs(x, u)
        roll = euler_from_quaternion(x[6:10])[0][0]
        times.append((k + 1) * dt)
        values.append([x[12], out["beta"][0], x[10], roll] if lateral else [x[11], out["alpha"][0]])
    return np.array(times), np.array(values)


@pytest.fixture(scope="module")
def plant():
    return F15Plant()


@pytest.fixture(scope="module")
def trim(plant):
    result = plant.trim(ALTITUDE_FT, calibrated_airspeed_kt=CAS_KT)
    assert result.success
    return result


@pytest.fixture(scope="module")
def modes(plant, trim):
    a, _ = linearise(plant, trim.x, trim.u)
    return flight_modes(a, float(np.linalg.norm(trim.x[3:6])))


def test_mass_properties_match_jsbsim(plant):
    fdm = _jsbsim_trimmed(integrator=None)
    mass = plant.data.mass
    assert mass.mass * 32.174049 == pytest.approx(fdm["inertia/weight-lbs"], rel=1e-4)
    expected = [fdm[f"inertia/{k}-slugs_ft2"] for k in ("ixx", "iyy", "izz", "ixz")]
    assert [mass.inertia[0, 0], mass.inertia[1, 1], mass.inertia[2, 2], mass.inertia[0, 2]] == (
        pytest.approx(expected, rel=1e-9)
    )
    assert mass.cg_structural_ft[[0, 2]] * 12 == pytest.approx(
        [fdm["inertia/cg-x-in"], fdm["inertia/cg-z-in"]], rel=1e-9
    )


def test_atmosphere_matches_jsbsim():
    fdm = load_f15(integrator=None)
    for altitude in (0.0, 10_000.0, 20_000.0, 40_000.0, 60_000.0):
        fdm["ic/h-sl-ft"] = altitude
        fdm.run_ic()
        temperature, pressure, density, sound = isa(altitude)
        assert temperature == pytest.approx(fdm["atmosphere/T-R"], rel=1e-5)
        assert pressure == pytest.approx(fdm["atmosphere/P-psf"], rel=1e-4)
        assert density == pytest.approx(fdm["atmosphere/rho-slugs_ft3"], rel=1e-4)
        assert sound == pytest.approx(fdm["atmosphere/a-fps"], rel=1e-5)


def test_trim_matches_jsbsim(plant, trim):
    fdm = _jsbsim_trimmed(integrator=None)
    assert np.linalg.norm(trim.x[3:6]) == pytest.approx(fdm["velocities/vt-fps"], rel=1e-4)
    d_alpha = np.degrees(trim.alpha) - fdm["aero/alpha-deg"]
    d_stab = np.degrees(trim.stabilator) - fdm["fcs/elevator-pos-deg"]
    assert abs(d_alpha) < 0.3, f"alpha differs by {d_alpha:.3f} deg"
    assert abs(d_stab) < 0.5, f"stabilator differs by {d_stab:.3f} deg"


def test_short_period_matches_jsbsim_doublet(modes):
    t, y, dt = _jsbsim_response(
        "fcs/elevator-cmd-norm", 0.01, ["velocities/q-rad_sec", "aero/alpha-rad"], 5.0
    )
    identified = _mode_near(era_eigenvalues(y[t > 1.2], dt, 4), modes.short_period[0])
    ratio = np.array(modes.short_period) / np.array(identified)
    assert np.all(np.abs(ratio - 1) < 0.15), f"ours {modes.short_period}, JSBSim {identified}"


def test_dutch_roll_matches_jsbsim_doublet(modes):
    outputs = ["velocities/r-rad_sec", "aero/beta-rad", "velocities/p-rad_sec", "attitude/phi-rad"]
    t, y, dt = _jsbsim_response("fcs/rudder-cmd-norm", 0.01, outputs, 12.0)
    identified = _mode_near(era_eigenvalues(y[t > 1.2], dt, 4), modes.dutch_roll[0])
    ratio = np.array(modes.dutch_roll) / np.array(identified)
    assert np.all(np.abs(ratio - 1) < 0.15), f"ours {modes.dutch_roll}, JSBSim {identified}"


@pytest.mark.parametrize("lateral", [False, True])
def test_identification_recovers_our_own_linearisation(plant, trim, modes, lateral):
    """The ERA procedure applied to our nonlinear plant returns its linearisation's modes."""
    dt = 1.0 / 120.0
    if lateral:
        surfaces, amplitude, duration, expected = [3], 0.01 * 0.5235, 12.0, modes.dutch_roll
    else:
        surfaces, amplitude, duration, expected = [0, 1], 0.01 * 0.26, 5.0, modes.short_period
    t, y = _plant_response(plant, trim, surfaces, amplitude, duration, dt, lateral)
    identified = _mode_near(era_eigenvalues(y[t > 1.2], dt, 4), expected[0])
    np.testing.assert_allclose(identified, expected, rtol=0.02)


def test_clq_sign_choice_moves_the_short_period_by_a_few_percent(trim):
    replica = F15Plant(F15Params(clq_sign="jsbsim"))
    replica_trim = replica.trim(ALTITUDE_FT, calibrated_airspeed_kt=CAS_KT)
    a, _ = linearise(replica, replica_trim.x, replica_trim.u)
    replica_modes = flight_modes(a, float(np.linalg.norm(trim.x[3:6])))
    physical_a, _ = linearise(F15Plant(), trim.x, trim.u)
    physical_modes = flight_modes(physical_a, float(np.linalg.norm(trim.x[3:6])))
    # Positive CLq adds lift with pitch rate: a slightly lower, still well damped short period.
    assert physical_modes.short_period[0] < replica_modes.short_period[0]
    assert physical_modes.short_period[0] == pytest.approx(replica_modes.short_period[0], rel=0.1)
    assert replica_trim.alpha == pytest.approx(trim.alpha, abs=1e-12)  # no pitch rate in trim


# ---------------------------------------------------------------- JSBSim's f15 as the truth plant
@pytest.fixture(scope="module")
def env_trim(plant):
    result = plant.trim(ALTITUDE_FT, ENV_AIRSPEED_FPS)
    assert result.success
    return result


@pytest.fixture(scope="module")
def truth(plant, env_trim):
    return JSBSimF15(plant, env_trim)


def test_jsbsim_trim_in_our_layout_agrees_with_our_trim(plant, env_trim):
    """JSBSim's own trim, mapped into our state layout, is our trim within the tolerances of
    :func:`test_trim_matches_jsbsim` (at the environment's 780 ft/s)."""
    fdm = trim_level(load_f15(), ALTITUDE_FT, airspeed_fps=ENV_AIRSPEED_FPS)
    x, y = plant_state(fdm, plant), measurement_truth(fdm)
    ours = env_trim.x
    assert x[2] == ALTITUDE_FT
    assert np.linalg.norm(x[3:6]) == pytest.approx(ENV_AIRSPEED_FPS, rel=1e-4)
    assert abs(np.arctan2(x[5], x[3]) - env_trim.alpha) < 0.3 * _DEG
    roll, pitch, yaw = (a[0] for a in euler_from_quaternion(x[6:10]))
    assert abs(pitch - env_trim.alpha) < 0.3 * _DEG  # level: pitch = alpha
    # JSBSim reports the heading as 2 pi: the mapping wraps it.
    assert abs(roll) < 1e-9 and abs(yaw) < 1e-9
    np.testing.assert_allclose(x[[4, 10, 11, 12, 17, 18]], 0.0, atol=1e-9)
    np.testing.assert_allclose(x[13:15], env_trim.throttle, atol=0.01)
    np.testing.assert_allclose(x[15:17], env_trim.stabilator, atol=0.5 * _DEG)
    # The measurement truth is JSBSim's own; its kinematic channels (airspeed, alpha, beta,
    # rates, attitude, altitude) must be those our measurement function gives the mapped state.
    np.testing.assert_allclose(y[:10], plant.h(x, env_trim.u)[:10], atol=1e-9)
    # Level trim: the specific force balances the apparent gravity. JSBSim's, at latitude 0 and
    # 20,000 ft, is 0.15 ft/s^2 (0.5 %) below our constant g: inverse-square gravity and the
    # centrifugal acceleration of the Earth's rotation.
    np.testing.assert_allclose(y[10:], plant.h(ours, env_trim.u)[10:], atol=0.2)


def test_jsbsim_starts_at_our_state_and_shares_our_attitude_convention(plant, env_trim, truth):
    x0 = env_trim.x.copy()
    x0[3:6] = [770.0, 25.0, 40.0]
    x0[6:10] = quaternion_from_euler(0.2, 0.1, 2.0)
    x0[10:13] = [0.02, -0.01, 0.015]
    x0[13:15] = [0.6, 0.8]
    x0[15:19] = [-0.03, -0.01, 0.02, -0.01]
    x, y = truth.reset(x0)
    # Round trip through JSBSim's initial conditions. The rudder differs by the FCS's yaw damper
    # (-0.001745 of travel per rad/s of yaw rate, here 1.4e-5 rad).
    np.testing.assert_allclose(x[:18], x0[:18], atol=1e-9)
    assert x[18] - x0[18] == pytest.approx(-0.001745 * x0[12] * plant.surface_max[3], rel=1e-6)
    # Independent of the mapping's Euler angles: our quaternion turns the body velocity into
    # JSBSim's own north-east-down velocity.
    fdm = truth.fdm
    ned = [
        fdm["velocities/v-north-fps"],
        fdm["velocities/v-east-fps"],
        -fdm["velocities/v-down-fps"],
    ]
    np.testing.assert_allclose(plant.f(x, env_trim.u)[:3], ned, rtol=1e-9)
    np.testing.assert_allclose(y[:10], plant.h(x, env_trim.u)[:10], atol=1e-9)
    # North and east are the distances flown (the mean NED velocity over one second).
    x1, _ = truth.advance(env_trim.u, plant.nominal_parameters, 1.0)
    after = [fdm["velocities/v-north-fps"], fdm["velocities/v-east-fps"]]
    np.testing.assert_allclose(x1[:2], 0.5 * (np.array(ned[:2]) + after), rtol=2e-3)


def test_fault_injection_freezes_the_left_half_in_jsbsim(plant, env_trim, truth):
    """A locked left half and a +2 deg stabilator command: JSBSim's elevator moves by half,
    the differential rolls the aircraft through the aileron as our plant rolls it."""
    p = plant.nominal_parameters.copy()
    p[0], p[4] = 0.0, env_trim.stabilator  # k = 0, b = where it is
    u = env_trim.u.copy()
    u[:2] += 2.0 * _DEG
    x, _ = truth.reset(env_trim.x)
    ours = env_trim.x
    for _ in range(25):
        x, _ = truth.advance(u, p, 0.02)
        ours = plant.step(plant.step(ours, u, p, 0.01), u, p, 0.01)
    fdm = truth.fdm
    assert fdm["fcs/elevator-pos-rad"] == pytest.approx(env_trim.stabilator + 1.0 * _DEG)
    assert fdm["fcs/left-aileron-pos-rad"] == pytest.approx(-2.0 * _DEG * truth.equivalent_aileron)
    assert x[15] == pytest.approx(env_trim.stabilator)  # frozen
    assert x[16] == pytest.approx(env_trim.stabilator + 2.0 * _DEG)
    assert x[17] == pytest.approx(0.0, abs=1e-12)
    # Roll and pitch rates after 0.5 s: JSBSim's f15 and our plant within 10 %.
    np.testing.assert_allclose(x[10:12], ours[10:12], rtol=0.1)
    assert x[10] < -0.1  # a real roll: 8.6 deg/s after 0.5 s

    # A hard-over to +5 deg: the elevator goes to the mean of +5 deg and the healthy half.
    p[4] = 5.0 * _DEG
    truth.reset(env_trim.x)
    truth.advance(env_trim.u, p, 0.2)
    assert truth.fdm["fcs/elevator-pos-rad"] == pytest.approx(
        0.5 * (5.0 * _DEG + env_trim.stabilator)
    )
    p[8] = 0.1
    with pytest.raises(ValueError, match="wing-damage"):
        truth.advance(env_trim.u, p, 0.02)


def test_jsbsim_environment_draws_what_ours_draws():
    """Same seed: the same initial state and the same sensor noise on either truth plant."""
    faults = [{"kind": "locked", "target": "stabilator_left", "onset": (6.0, 10.0)}]
    theirs, ours = (
        cls(episode_time=1.0, faults=faults) for cls in (JSBSimF15FaultEnv, F15FaultEnv)
    )
    obs_j, info_j = theirs.reset(seed=4)
    obs_o, info_o = ours.reset(seed=4)
    np.testing.assert_allclose(info_j["state"][:18], info_o["state"][:18], atol=1e-9)
    np.testing.assert_allclose(obs_j[:10], obs_o[:10], atol=1e-9)  # the kinematic channels
    assert info_j["fault"]["faults"] == info_o["fault"]["faults"]


@pytest.mark.slow
def test_estimation_script_robustness_row_on_one_seed(tmp_path):
    out = tmp_path / "estimation.json"
    load_script("estimation.py").main(
        ["--seeds", "1", "--episode-time", "2.6", "--onset", "1.2", "1.2",
         "--scenarios", "A_jsbsim", "--json", str(out)],
    )  # fmt: skip
    scenario = json.loads(out.read_text())["scenarios"]["A_jsbsim"]
    assert scenario["truth"] == "jsbsim" and scenario["lost_aircraft"] == 0
    assert set(scenario["filters"]) == {"srukf", "srukf_small_alpha", "ekf", "ukf"}
    for entry in scenario["filters"].values():
        # The 2.6 s episode has no post-fault window (5 s after the onset).
        windows = ("pre_fault", "transient")
        figures = [entry["anis"], *(entry["anees"][w] for w in windows)]
        figures += [group[w] for group in entry["rmse"].values() for w in windows]
        assert all(v is not None and np.isfinite(v) for v in figures)
        assert entry["fallbacks"] == 0 and entry["divergences"] == 0
        assert entry["t_detect_s"]["missed"] == 0
