"""Tether plant models against closed forms, conservation laws, limits and a second integrator."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from controllers.numdiff import jacobian
from tether_env.physics import rigid_tether as rigid
from tether_env.physics.flexible_tether import FlexibleTether, rigid_equivalent
from tether_env.physics.tether_units import TetherParameters

# ---------------------------------------------------------------------------------- units


def test_units_match_the_design_figures():
    p = TetherParameters()
    assert p.orbit_radius == pytest.approx(6778.137e3)
    assert p.orbit_rate == pytest.approx(1.131367e-3, rel=1e-6)
    assert p.orbit_period / 60 == pytest.approx(92.56, abs=0.01)
    assert p.force_unit == pytest.approx(12.80, abs=0.005)
    assert p.stiffness_ratio == pytest.approx(4687.5, rel=1e-3)
    assert p.mass_ratio == pytest.approx(0.040)
    assert p.radius_ratio == pytest.approx(338.9, abs=0.05)
    # u = 3 holds 20 km: 38.4 N; a control sample of 0.01 is 8.84 s
    assert p.tension_to_newtons(3.0) == pytest.approx(38.40, abs=0.02)
    assert p.tension_from_newtons(p.tension_to_newtons([0.15, 3.0])) == pytest.approx([0.15, 3])
    assert p.seconds(0.01) == pytest.approx(8.84, abs=0.005)


def test_units_reject_nonphysical_data():
    with pytest.raises(ValueError):
        TetherParameters(axial_stiffness=-1.0)
    with pytest.raises(ValueError):
        TetherParameters(linear_density=math.nan)


# ---------------------------------------------------------------------------------- rigid rod


def _length_hold(x):
    """Tension that makes Lambda'' = 0 (eq. 28), so Lambda stays fixed from Lambda' = 0."""
    theta, rate, lam, _ = x
    return lam * ((rate + 1.0) ** 2 + 3.0 * math.cos(theta) ** 2 - 1.0)


def _rigid_rhs(t, x, u_of_x):
    return rigid.dynamics(x[None, :], np.array([[u_of_x(x)]]))[0]


def test_analytic_jacobians_match_complex_step():
    rng = np.random.default_rng(0)
    x = np.column_stack(
        [
            rng.uniform(-1, 1, 20),
            rng.normal(size=20),
            rng.uniform(0.05, 1.2, 20),
            rng.normal(size=20),
        ]
    )
    u = rng.uniform(0, 6, (20, 1))
    a, b = rigid.jacobians(x, u)
    xu = np.hstack([x, u])
    numeric = jacobian(lambda z: rigid.dynamics(z[:, :4], z[:, 4:]), xu, method="complex")
    np.testing.assert_allclose(a, numeric[:, :, :4], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(b, numeric[:, :, 4:], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("lam", [0.05, 0.3, 1.0])
def test_equilibrium_tension_is_three_lambda(lam):
    x = np.array([[0.0, 0.0, lam, 0.0]])
    np.testing.assert_allclose(rigid.dynamics(x, np.array([[3.0 * lam]])), 0.0, atol=1e-15)
    # a little less tension and the subsatellite climbs (retrieval is unstable without control)
    assert rigid.dynamics(x, np.array([[2.9 * lam]]))[0, 3] > 0


def test_small_libration_frequency_is_sqrt3():
    sol = solve_ivp(
        _rigid_rhs,
        (0.0, 20.0),
        [1e-4, 0.0, 0.7, 0.0],
        args=(_length_hold,),
        method="DOP853",
        rtol=1e-12,
        atol=1e-15,
        dense_output=True,
    )
    t = np.linspace(0.0, 20.0, 200_001)
    theta = sol.sol(t)[0]
    crossings = t[:-1][np.diff(np.sign(theta)) != 0]
    period = 2.0 * np.mean(np.diff(crossings))
    assert 2.0 * math.pi / period == pytest.approx(math.sqrt(3.0), rel=1e-6)
    assert np.ptp(sol.sol(t)[2]) < 1e-10  # the length really is held


def test_libration_integral_is_conserved_at_fixed_length():
    sol = solve_ivp(
        _rigid_rhs,
        (0.0, 15.0),
        [0.8, 0.3, 0.5, 0.0],
        args=(_length_hold,),
        method="DOP853",
        rtol=1e-12,
        atol=1e-14,
    )
    theta, rate = sol.y[0], sol.y[1]
    integral = 0.5 * rate**2 - 1.5 * np.cos(theta) ** 2
    assert np.ptp(integral) < 1e-9
    assert np.ptp(theta) > 1.0  # a large libration, so the test exercises the nonlinearity


def _augmented_rhs(t, z, u):
    x = z[:4]
    xdot = rigid.dynamics(x[None, :], np.array([[u]]))[0]
    return np.append(xdot, 0.5 * np.sum((x - [0.0, 0.0, 0.05, 0.0]) ** 2))


def test_rk4_sample_matches_dop853_state_and_cost_at_fourth_order():
    def cost(theta, rate, lam, lam_rate):
        return 0.5 * (theta**2 + rate**2 + (lam - 0.05) ** 2 + lam_rate**2)

    tensions = np.linspace(0.5, 3.5, 50)
    z = np.array([0.2, 0.1, 0.6, -0.2, 0.0])
    for u in tensions:
        z = solve_ivp(_augmented_rhs, (0, 0.01), z, args=(u,), rtol=1e-13, atol=1e-14).y[:, -1]
    errors = []
    for substeps in (1, 2):
        x, total = (0.2, 0.1, 0.6, -0.2), 0.0
        for u in tensions:
            x, c = rigid.rk4_sample(x, u, 0.01, substeps, cost)
            total += c
        errors.append(np.abs(np.append(x, total) - z).max())
    assert errors[0] < 1e-8
    assert 12 < errors[0] / errors[1] < 20  # fourth order: halving the step gains 16x


def test_rk4_sample_batched_arrays_equal_floats():
    xs = np.array([[0.2, 0.1, 0.6, -0.2], [-0.4, 0.0, 1.0, 0.1]])
    us = np.array([1.0, 4.0])
    batched, _ = rigid.rk4_sample(tuple(xs.T), us, 0.01, 3, None, np.sin, np.cos)
    for k in range(2):
        single, _ = rigid.rk4_sample(tuple(xs[k]), us[k], 0.01, 3)
        np.testing.assert_allclose(np.array(batched)[:, k], single, rtol=1e-15, atol=1e-15)


# ---------------------------------------------------------------------------------- flexible


def _continuous_tension(model, s, tip):
    """Tension at height s of a continuous tether of density rho hanging to a tip mass m at
    height ``tip`` on the local vertical (integral of the outward specific force)."""
    rho, big_r = model.density, model.radius
    if model.gravity == "hill":
        return 3.0 * tip + rho * 1.5 * (tip**2 - s**2)

    def antiderivative(x):
        return 0.5 * (big_r + x) ** 2 + big_r**3 / (big_r + x)

    tip_force = (big_r + tip) - big_r**3 / (big_r + tip) ** 2
    return tip_force + rho * (antiderivative(tip) - antiderivative(s))


@pytest.mark.parametrize("gravity", ["exact", "hill"])
def test_static_tension_matches_continuous_gravity_gradient_distribution(gravity):
    errors = []
    for n in (5, 10, 20):
        model = FlexibleTether(n_beads=n, gravity=gravity)
        heights, tension, hold = model.equilibrium(1.0)
        nodes = np.concatenate(([0.0], heights))
        midpoints = 0.5 * (nodes[1:] + nodes[:-1])
        exact = _continuous_tension(model, midpoints, heights[-1])
        errors.append(np.max(np.abs(tension - exact)))
        # the equilibrium is one: the model's own accelerations vanish under the hold tension
        model.reset_equilibrium(1.0)
        acc = model.accelerations(model.positions, model.velocities, hold)
        assert np.max(np.abs(acc)) < 1e-7
    assert errors[0] < model.density * 0.2**2  # O(rho Delta^2): the half tip cell
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.1)
    assert errors[1] / errors[2] == pytest.approx(4.0, rel=0.1)


def test_equilibrium_figures_of_the_design_note():
    exact, hill = FlexibleTether(gravity="exact"), FlexibleTether(gravity="hill")
    assert exact.equilibrium(1.0)[2] == pytest.approx(3.0530, abs=1e-4)
    assert hill.equilibrium(1.0)[2] == pytest.approx(3.0620, abs=1e-4)
    exact.reset_equilibrium(1.0)
    assert exact.rigid_state()[2] == pytest.approx(1.00065, abs=1e-5)  # 13 m of stretch


def _libration_run(model, samples, tension):
    values = [model.jacobi_integral(tension)]
    for _ in range(samples):
        model.advance(tension, 0.01)
        values.append(model.jacobi_integral(tension))
    return np.array(values)


def test_jacobi_integral_is_conserved_without_damping():
    drift = {}
    for integrator, factor in (("rk4", 0.5), ("verlet", 0.8), ("verlet", 0.4)):
        model = FlexibleTether(damping_ratio=0.0, integrator=integrator, step_factor=factor)
        hold = model.reset_equilibrium(1.0, theta=0.2)
        values = _libration_run(model, 60, hold)
        assert model.n_beads == 5  # no bead was taken in
        drift[integrator, factor] = np.ptp(values) / np.abs(values).max()
    assert drift["rk4", 0.5] < 1e-10
    assert drift["verlet", 0.8] < 1e-6
    # second order: halving the step cuts the Verlet energy error about 4x
    assert 3.0 < drift["verlet", 0.8] / drift["verlet", 0.4] < 5.0


def test_jacobi_integral_decreases_with_damping():
    model = FlexibleTether(damping_ratio=0.05, integrator="rk4")
    hold = model.reset_equilibrium(1.0, theta=0.2, length_rate=0.05)
    values = _libration_run(model, 60, hold)
    steps = np.diff(values)
    assert np.all(steps <= 1e-12 * np.abs(values).max())
    assert values[0] - values[-1] > 0


def test_flexible_integrators_match_dop853():
    model = FlexibleTether(gravity="exact")
    model.reset_equilibrium(1.0, theta=0.1, rate=0.05, length_rate=-0.05)
    start = np.concatenate([model.positions.ravel(), model.velocities.ravel()])
    shape = model.positions.shape

    def rhs(t, y):
        half = y.size // 2
        p, v = y[:half].reshape(shape), y[half:].reshape(shape)
        return np.concatenate([v.ravel(), model.accelerations(p, v, 3.2).ravel()])

    reference = solve_ivp(rhs, (0, 0.05), start, method="DOP853", rtol=1e-12, atol=1e-13)
    tip = reference.y[:, -1].reshape(2, *shape)[:, -1]

    def tip_error(integrator, step_factor):
        run = FlexibleTether(gravity="exact", integrator=integrator, step_factor=step_factor)
        run.reset_equilibrium(1.0, theta=0.1, rate=0.05, length_rate=-0.05)
        for _ in range(5):
            run.advance(3.2, 0.01)
        return np.max(np.abs(run.positions[-1] - tip[0]))

    rk4, verlet = tip_error("rk4", 0.8), tip_error("verlet", 0.8)
    assert rk4 < 1e-8 and verlet < 2e-7
    assert rk4 / tip_error("rk4", 0.4) > 10  # fourth order (16x) ...
    assert 3.5 < verlet / tip_error("verlet", 0.4) < 4.5  # ... and second order (4x)


def _retrieval_errors(scale):
    parameters = TetherParameters(axial_stiffness=60_000.0 * scale, linear_density=1e-3 / scale)
    model = FlexibleTether(parameters, gravity="hill")
    model.reset_equilibrium(1.0)
    x = model.rigid_state()
    errors = []
    for k in range(150):
        u = 3.2 + 0.2 * math.sin(0.05 * k)
        model.advance(u, 0.01)
        x, _ = rigid.rk4_sample(x, u, 0.01, 1)
        errors.append(np.subtract(model.rigid_state(), x))
    errors = np.abs(errors).max(axis=0)
    return errors[0], errors[2]


def test_flexible_converges_to_rigid_as_stiffness_grows_and_mass_vanishes():
    """EA x4 and rho / 4 each time: theta and Lambda errors fall ~4x (first order in mass)."""
    errors = np.array([_retrieval_errors(scale) for scale in (1.0, 4.0, 16.0)])
    ratios = errors[:-1] / errors[1:]
    assert np.all(ratios > 3.0) and np.all(ratios < 5.0), ratios


def test_mass_bookkeeping_through_bead_capture():
    model = FlexibleTether(three_dimensional=True)
    model.reset_equilibrium(1.0)
    total = model.total_mass
    reeled = 0
    for _ in range(500):
        theta, rate, lam, lam_rate = model.rigid_state()
        reeled += model.advance(3.0 * lam + 1.0 + 3.0 * lam_rate, 0.01).beads_reeled
        assert model.total_mass == total
        represented = model.masses.sum()
        expected = 1.0 + model.density * model.deployed_length
        assert abs(represented - expected) <= model.density * model.rest_length
        if lam < 0.25:
            break
    assert reeled >= 3 and model.n_beads == 5 - reeled
    assert model.reeled_mass == pytest.approx(reeled * model.density * model.rest_length)
    np.testing.assert_array_equal(model.positions[:, 2], 0.0)  # in-plane motion stays in-plane


@pytest.mark.parametrize(
    ("gravity", "frequency", "tolerance"),
    [("hill", 2.0, 1e-6), ("exact", math.sqrt(4.0 - 6.0 / 338.9), 1e-4)],
)
def test_out_of_plane_libration_frequency(gravity, frequency, tolerance):
    """2 in Hill gravity; sqrt(4 - 6 l / r0) in exact gravity (the linearised out-of-plane motion
    about the local vertical, l / r0 = 1 / 338.9)."""
    model = FlexibleTether(gravity=gravity, three_dimensional=True)
    hold = model.reset_equilibrium(1.0)
    velocities = model.velocities
    velocities[:, 2] = 1e-4 * model.positions[:, 0]  # a small out-of-plane swing
    model.set_state(model.positions, velocities)
    times, z = [0.0], [model.positions[-1, 2]]
    for k in range(700):
        model.advance(hold, 0.01)
        times.append(0.01 * (k + 1))
        z.append(model.positions[-1, 2])
    z = np.array(z)
    cross = np.flatnonzero(np.sign(z[1:]) != np.sign(z[:-1]))[1:]  # skip the start at z = 0
    t = np.array(times)[cross] + 0.01 * z[cross] / (z[cross] - z[cross + 1])
    assert cross.size >= 3
    assert math.pi / np.mean(np.diff(t)) == pytest.approx(frequency, rel=tolerance)


@pytest.mark.parametrize("three_dimensional", [False, True])
def test_rigid_state_map_and_reel_readings(three_dimensional):
    model = FlexibleTether(three_dimensional=three_dimensional)
    model.reset_equilibrium(1.0, theta=0.3, rate=0.2, length_rate=-0.1)
    rng = np.random.default_rng(1)
    positions, velocities = model.positions, model.velocities
    positions[1:] += 0.01 * rng.normal(size=positions[1:].shape)
    velocities[1:] += 0.01 * rng.normal(size=velocities[1:].shape)
    model.set_state(positions, velocities)
    tip, tip_rate = positions[-1], velocities[-1]
    np.testing.assert_allclose(model.rigid_state(), rigid_equivalent(tip, tip_rate), rtol=1e-13)
    # the map against its definition, by finite differences of the tip's motion
    dt = 1e-6
    ahead = rigid_equivalent(tip + dt * tip_rate, tip_rate)
    behind = rigid_equivalent(tip - dt * tip_rate, tip_rate)
    theta_rate = (ahead[0] - behind[0]) / (2 * dt)
    length_rate = (ahead[2] - behind[2]) / (2 * dt)
    assert model.rigid_state()[1] == pytest.approx(theta_rate, rel=1e-7)
    assert model.rigid_state()[3] == pytest.approx(length_rate, rel=1e-7)
    first = positions[1]
    assert model.deployed_length == pytest.approx(np.linalg.norm(first) + 4 * model.rest_length)
    assert model.reel_rate == pytest.approx(first @ velocities[1] / np.linalg.norm(first))
