"""Physics of the F-15-like plant: closed forms, conservation, limits and a second method."""

import numpy as np
import pytest

from controllers.f15 import linearise
from tether_env.physics.atmosphere import EARTH_RADIUS_FT, calibrated_to_true_airspeed, isa
from tether_env.physics.f15 import (
    NOMINAL_PARAMETERS,
    STATE_NAMES,
    F15Params,
    F15Plant,
    euler_from_quaternion,
    flight_modes,
    quaternion_from_euler,
)
from tether_env.physics.f15_data import load_f15_data

pytest.importorskip("jsbsim")  # the aircraft data ships with the jsbsim package


@pytest.fixture(scope="module")
def plant():
    return F15Plant()


@pytest.fixture(scope="module")
def trim(plant):
    result = plant.trim(altitude_ft=20_000.0, airspeed_fps=780.0)
    assert result.success, result.message
    return result


def geometric(h_geopotential):
    return EARTH_RADIUS_FT * h_geopotential / (EARTH_RADIUS_FT - h_geopotential)


def test_isa_standard_values():
    # US Standard Atmosphere 1976 at geopotential 0, 11 km and 20 km (temperatures exact).
    t0, p0, rho0, a0 = isa(0.0)
    assert (t0, p0) == pytest.approx((518.67, 2116.22))
    assert rho0 == pytest.approx(0.0023769, rel=1e-4)
    assert a0 == pytest.approx(1116.45, rel=1e-4)
    t11, p11, _, _ = isa(geometric(36_089.24))
    assert t11 == pytest.approx(389.97, abs=1e-2)
    assert p11 == pytest.approx(472.68, rel=1e-3)
    t20, p20, _, _ = isa(geometric(65_616.8))
    assert t20 == pytest.approx(389.97, abs=1e-2)  # isothermal layer
    assert p20 == pytest.approx(114.35, rel=1e-3)
    assert calibrated_to_true_airspeed(500.0, 0.0) == pytest.approx(500.0, rel=1e-12)


def test_trim_is_steady(plant, trim):
    xdot = plant.f(trim.x, trim.u)
    assert np.max(np.abs(xdot[3:])) < 1e-8
    assert xdot[0] == pytest.approx(780.0)
    assert 0 < trim.throttle < 1 and plant.surface_min[0] < trim.stabilator < 0


def test_free_fall_follows_exact_kinematics():
    data = load_f15_data()
    off = F15Plant(
        F15Params(coefficient_scale=dict.fromkeys(data.aero.names, 0.0), thrust_scale=0.0),
        data=data,
    )
    g = off.params.gravity_fps2
    x0 = np.zeros(19)
    x0[2], x0[3], x0[5] = 30_000.0, 700.0, 20.0
    x0[6] = 1.0
    x, dt, n = x0.copy(), 0.01, 500
    u = np.array([0.0, 0.0, 0.0, 0.0, 0.0])
    for _ in range(n):
        x = off.step(x, u, dt=dt)
    t = n * dt
    # RK4 is exact on these quadratic trajectories.
    assert x[0] == pytest.approx(700.0 * t, rel=1e-12)
    assert x[2] == pytest.approx(30_000.0 - 20.0 * t - 0.5 * g * t**2, rel=1e-12)
    assert x[5] == pytest.approx(20.0 + g * t, rel=1e-12)
    np.testing.assert_allclose(x[[1, 4, 7, 8, 9, 10, 11, 12]], 0.0, atol=1e-12)


@pytest.mark.slow
def test_trim_stays_level_for_60_s(plant, trim):
    x = trim.x.copy()
    for _ in range(6000):
        x = plant.step(x, trim.u, dt=0.01)
    roll, pitch, yaw = euler_from_quaternion(x[6:10])
    assert abs(x[2] - trim.x[2]) < 0.5
    assert np.linalg.norm(x[3:6]) == pytest.approx(780.0, abs=0.05)
    assert abs(roll[0]) < 1e-9 and abs(yaw[0]) < 1e-9
    assert pitch[0] == pytest.approx(trim.alpha, abs=1e-4)


def test_quaternion_stays_unit_norm_in_a_roll(plant, trim):
    u = trim.u.copy()
    u[2] = 0.2  # aileron
    u[3] = -0.05
    x = trim.x.copy()
    norms = []
    for _ in range(300):
        x = plant.step(x, u, dt=0.01)
        norms.append(np.linalg.norm(x[6:10]))
    assert np.max(np.abs(np.array(norms) - 1.0)) < 4e-16
    roll, _, _ = euler_from_quaternion(x[6:10])
    assert abs(roll[0]) > 0.5  # the aircraft did roll


def test_euler_quaternion_round_trip():
    angles = np.array([[0.3, -0.2, 2.5], [-1.2, 0.6, -0.4]])
    q = quaternion_from_euler(*angles.T)
    np.testing.assert_allclose(np.stack(euler_from_quaternion(q), axis=1), angles, atol=1e-14)


def test_batched_and_single_agree_bitwise(plant, trim):
    rng = np.random.default_rng(3)
    scale = np.r_[10, 10, 100, 10, 10, 10, 0.01, 0.01, 0.01, 0.01, 0.1, 0.1, 0.1, 0.1, 0.1,
                  0.05, 0.05, 0.05, 0.05]  # fmt: skip
    x = trim.x + rng.normal(size=(16, 19)) * scale
    x[:, 6:10] /= np.linalg.norm(x[:, 6:10], axis=1, keepdims=True)
    u = trim.u + 0.05 * rng.normal(size=(16, 5))
    p = NOMINAL_PARAMETERS + 0.02 * rng.normal(size=(16, 10))
    batch_f, batch_step, batch_h = plant.f(x, u, p), plant.step(x, u, p), plant.h(x, u, p)
    for i in range(16):
        assert np.array_equal(batch_f[i], plant.f(x[i], u[i], p[i]))
        assert np.array_equal(batch_step[i], plant.step(x[i], u[i], p[i]))
        assert np.array_equal(batch_h[i], plant.h(x[i], u[i], p[i]))


def test_jacobians_agree_with_finite_differences(plant, trim):
    # Away from table breakpoints and |beta| = 0, where the model is smooth.
    x = trim.x.copy()
    x[2] += 123.0
    x[4] = 3.0
    x[10:13] = [0.01, -0.02, 0.015]
    u = trim.u + np.array([0.002, -0.001, 0.01, 0.005, 0.0])
    a_complex, b_complex = linearise(plant, x, u, method="complex")
    a_central, b_central = linearise(plant, x, u, method="central")
    np.testing.assert_allclose(a_complex, a_central, rtol=2e-5, atol=1e-7)
    np.testing.assert_allclose(b_complex, b_central, rtol=2e-5, atol=1e-7)


def test_differential_stabilator_rolling_moment_closed_form(plant, trim):
    d = 2.0 * np.pi / 180
    u = trim.u.copy()
    x_sym = trim.x.copy()
    x_sym[15:17] = -5.0 * np.pi / 180  # both halves stay negative: the mean |deflection| holds
    x_diff = x_sym.copy()
    x_diff[15] += d
    x_diff[16] -= d
    delta = plant.f(x_diff, u)[10:13] - plant.f(x_sym, u)[10:13]
    moment = plant.data.mass.inertia @ delta
    qbar = plant.outputs(trim.x, u)["qbar"][0]
    clde = plant.data.aero.value[plant.data.aero.index("aero/coefficient/CLDe")]
    expected = qbar * plant.data.wing_area * 0.5 * clde * 2 * d * plant.params.stabilator_arm_ft
    assert moment[0] == pytest.approx(expected, rel=1e-9)
    np.testing.assert_allclose(moment[1:], 0.0, atol=1e-6 * expected)
    assert expected > 0  # left trailing edge down lifts the left side: roll to the right


def test_locked_parameters_hold_the_actuator(plant, trim):
    p = NOMINAL_PARAMETERS.copy()
    p[0], p[4] = 0.0, trim.x[15]  # left stabilator locked where it is
    u = trim.u.copy()
    u[:2] += 0.1
    x = trim.x.copy()
    for _ in range(50):
        x = plant.step(x, u, p)
    assert x[15] == trim.x[15]
    assert x[16] > trim.x[16] + 0.05


def test_actuator_rate_and_position_limits(plant, trim):
    u = trim.u.copy()
    u[3] = 10.0  # far beyond the rudder's travel
    x = trim.x.copy()
    x = plant.step(x, u, dt=0.01)
    assert x[18] == pytest.approx(plant.surface_rate[3] * 0.01, rel=1e-12)
    for _ in range(200):
        x = plant.step(x, u, dt=0.01)
    assert x[18] == pytest.approx(plant.surface_max[3], rel=1e-9)


def test_clq_sign_option_changes_only_clq():
    physical, jsbsim = load_f15_data(), load_f15_data(clq_sign="jsbsim")
    i = physical.aero.index("aero/coefficient/CLq")
    assert physical.aero.value[i] == -jsbsim.aero.value[i] > 0
    others = np.arange(len(physical.aero.names)) != i
    np.testing.assert_array_equal(physical.aero.value[others], jsbsim.aero.value[others])


def test_modes_of_the_linearisation_are_classical(plant, trim):
    a, _ = linearise(plant, trim.x, trim.u)
    modes = flight_modes(a, 780.0)
    assert 1.0 < modes.short_period[0] < 6.0 and modes.short_period[1] > 0.3
    assert modes.phugoid[0] < 0.2
    assert 1.0 < modes.dutch_roll[0] < 6.0 and 0 < modes.dutch_roll[1] < 0.5
    assert len(STATE_NAMES) == a.shape[0]


def test_mismatch_knob_changes_the_prior(trim):
    prior = F15Plant(F15Params(coefficient_scale={"aero/coefficient/Cmalpha": 0.8}))
    truth = F15Plant()
    a_prior, _ = linearise(prior, trim.x, trim.u)
    a_truth, _ = linearise(truth, trim.x, trim.u)
    assert (
        flight_modes(a_prior, 780.0).short_period[0] < flight_modes(a_truth, 780.0).short_period[0]
    )
    with pytest.raises(ValueError, match="unknown coefficients"):
        F15Plant(F15Params(coefficient_scale={"aero/coefficient/nope": 1.0}))
