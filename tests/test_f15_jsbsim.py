"""The F-15-like plant against JSBSim's own f15 (the model our tables come from).

Modes are identified from JSBSim's free response after a small doublet with the eigensystem
realisation algorithm (ERA): a block Hankel matrix of the sampled outputs, truncated SVD, and
the eigenvalues of the realised state matrix mapped to continuous time. JSBSim integrates the
rotational rates with rectangular Euler by default, which at its 120 Hz removes ~12 % of the
Dutch-roll damping (0.092 against 0.103 at 960 Hz); these tests switch all four JSBSim
integrators to Adams-Bashforth 3 so that the comparison is between the models, not the
integrators.
"""

import numpy as np
import pytest

from tether_env.physics.atmosphere import isa
from tether_env.physics.f15 import F15Params, F15Plant, euler_from_quaternion, flight_modes

jsbsim = pytest.importorskip("jsbsim")

ALTITUDE_FT, CAS_KT = 20_000.0, 350.0
_ADAMS_BASHFORTH_3 = 4
_INTEGRATORS = (
    "simulation/integrator/rate/rotational",
    "simulation/integrator/rate/translational",
    "simulation/integrator/position/rotational",
    "simulation/integrator/position/translational",
)


def _jsbsim_trimmed(integrator=_ADAMS_BASHFORTH_3):
    fdm = jsbsim.FGFDMExec(None)
    fdm.set_debug_level(0)
    fdm.load_model("f15")
    if integrator is not None:
        for name in _INTEGRATORS:
            fdm[name] = integrator
    fdm["ic/h-sl-ft"] = ALTITUDE_FT
    fdm["ic/vc-kts"] = CAS_KT
    fdm["ic/gamma-deg"] = 0.0
    fdm.run_ic()
    fdm["propulsion/set-running"] = -1
    fdm["simulation/do_simple_trim"] = 1
    return fdm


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
    a, _ = plant.linearise(trim.x, trim.u)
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
    fdm = jsbsim.FGFDMExec(None)
    fdm.set_debug_level(0)
    fdm.load_model("f15")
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
    a, _ = replica.linearise(replica_trim.x, replica_trim.u)
    replica_modes = flight_modes(a, float(np.linalg.norm(trim.x[3:6])))
    physical_a, _ = F15Plant().linearise(trim.x, trim.u)
    physical_modes = flight_modes(physical_a, float(np.linalg.norm(trim.x[3:6])))
    # Positive CLq adds lift with pitch rate: a slightly lower, still well damped short period.
    assert physical_modes.short_period[0] < replica_modes.short_period[0]
    assert physical_modes.short_period[0] == pytest.approx(replica_modes.short_period[0], rel=0.1)
    assert replica_trim.alpha == pytest.approx(trim.alpha, abs=1e-12)  # no pitch rate in trim
