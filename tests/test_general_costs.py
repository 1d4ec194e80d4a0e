"""General running and terminal costs (``running_cost``, ``terminal_cost``) against independent
references: scipy's solve_bvp on the same necessary conditions, and the quadratic problem
written as a general cost."""

import numpy as np
import pytest
from scipy.integrate import solve_bvp

from controllers.pseudospectral import OptimalControlProblem, solve_ocp
from controllers.tether import STATIONKEEPING_X0, stationkeeping_problem

# --- x' = -x^3 + u, L = x^4/4 + u^2/2 + (1 - cos x), phi = cosh(x - 1/2) ------------------------
CUBIC_X0, CUBIC_T = 1.5, 2.0


def cubic_dynamics(x, u, t):
    return -(x**3) + u


def cubic_running_cost(x, u, t):
    return x[:, 0] ** 4 / 4 + u[:, 0] ** 2 / 2 + (1 - np.cos(x[:, 0]))


def cubic_terminal_cost(x):
    return np.cosh(x[:, 0] - 0.5)


def cubic_running_derivatives(x, u, t):
    k = len(t)
    l_xx = (3 * x[:, 0] ** 2 + np.cos(x[:, 0])).reshape(k, 1, 1)
    return x**3 + np.sin(x), u, l_xx, np.zeros((k, 1, 1)), np.ones((k, 1, 1))


def cubic_terminal_derivatives(x):
    return np.sinh(x - 0.5), np.cosh(x - 0.5)[:, :, None]


def cubic_problem(**kwargs):
    options = dict(running_cost=cubic_running_cost, terminal_cost=cubic_terminal_cost)
    options.update(kwargs)
    return OptimalControlProblem(cubic_dynamics, 1, 1, CUBIC_T, 0.0, 0.0, **options)


def cubic_reference():
    """The necessary conditions by solve_bvp: u = -lam, lam' = -(x^3 + sin x - 3 x^2 lam),
    lam(T) = sinh(x(T) - 1/2), and the cost as a third state c' = L."""

    def odes(t, y):
        x, lam, _ = y
        u = -lam
        return np.vstack(
            [-(x**3) + u, -(x**3 + np.sin(x) - 3 * x**2 * lam), x**4 / 4 + u**2 / 2 + 1 - np.cos(x)]
        )

    def bc(ya, yb):
        return np.array([ya[0] - CUBIC_X0, yb[1] - np.sinh(yb[0] - 0.5), ya[2]])

    t = np.linspace(0, CUBIC_T, 50)
    sol = solve_bvp(odes, bc, t, np.zeros((3, t.size)), tol=1e-10, max_nodes=100000)
    assert sol.success, sol.message
    end = sol.sol(CUBIC_T)
    return sol, end[2] + np.cosh(end[0] - 0.5)


@pytest.mark.parametrize("method", ["newton", "ql"])
def test_non_quadratic_problem_matches_solve_bvp(method):
    """The collocation converges spectrally (measured: J error 2e-3 at N = 10, 4e-6 at N = 20,
    1e-11 at N = 40), so at N = 40 it agrees with solve_bvp (tol 1e-10) to the BVP's own
    accuracy."""
    sol, cost = cubic_reference()
    result = solve_ocp(cubic_problem(), [CUBIC_X0], degree=40, method=method, tol=1e-12)
    assert result.success, result.message
    assert result.cost == pytest.approx(cost, abs=1e-9)
    y = sol.sol(result.t)
    np.testing.assert_allclose(result.x[:, 0], y[0], atol=1e-9)
    np.testing.assert_allclose(result.lam[:, 0], y[1], atol=1e-9)
    np.testing.assert_allclose(result.u[:, 0], -y[1], atol=1e-9)
    coarse = solve_ocp(cubic_problem(), [CUBIC_X0], degree=10, method=method, tol=1e-12)
    assert abs(coarse.cost - cost) > 100 * abs(result.cost - cost)  # the error is resolution


# --- A pendulum with a periodic angle cost, mixed with the quadratic control weight ------------
def pendulum(x, u, t):
    return np.stack([x[:, 1], -np.sin(x[:, 0]) + u[:, 0]], axis=1)


def test_periodic_angle_cost_on_a_pendulum_matches_solve_bvp():
    """L = 2 (1 + cos theta) + 0.1 omega^2 + u^2 / 2 (the last term as the quadratic R),
    phi = 5 (1 + cos theta(T)): hold the pendulum near upright, a cost that is periodic in
    the angle (no quadratic form measures it)."""
    x0, horizon = np.array([np.pi - 0.6, 0.0]), 4.0
    problem = OptimalControlProblem(
        pendulum, 2, 1, horizon, np.zeros((2, 2)), 1.0,
        running_cost=lambda x, u, t: 2 * (1 + np.cos(x[:, 0])) + 0.1 * x[:, 1] ** 2,
        terminal_cost=lambda x: 5 * (1 + np.cos(x[:, 0])),
        x_desired=[np.pi, 0.0],  # with Q = 0 only the first guess: upright
    )  # fmt: skip
    result = solve_ocp(problem, x0, degree=40, tol=1e-12)
    assert result.success, result.message

    def odes(t, y):
        theta, omega, lam1, lam2, _ = y
        u = -lam2
        return np.vstack(
            [
                omega,
                -np.sin(theta) + u,
                2 * np.sin(theta) + lam2 * np.cos(theta),
                -(0.2 * omega + lam1),
                2 * (1 + np.cos(theta)) + 0.1 * omega**2 + u**2 / 2,
            ]
        )

    def bc(ya, yb):
        return np.array([ya[0] - x0[0], ya[1] - x0[1], yb[2] + 5 * np.sin(yb[0]), yb[3], ya[4]])

    t = np.linspace(0, horizon, 60)
    guess = np.vstack([np.interp(t, result.t, v) for v in (*result.x.T, *result.lam.T)])
    guess = np.vstack([guess, np.zeros(t.size)])
    sol = solve_bvp(odes, bc, t, guess, tol=1e-10, max_nodes=100000)
    assert sol.success, sol.message
    end = sol.sol(horizon)
    assert result.cost == pytest.approx(end[4] + 5 * (1 + np.cos(end[0])), abs=1e-8)
    y = sol.sol(result.t)
    np.testing.assert_allclose(result.x, y[:2].T, atol=1e-8)
    np.testing.assert_allclose(result.u[:, 0], -y[3], atol=1e-8)


# --- The quadratic problem written as a general cost -------------------------------------------
def test_quadratic_cost_as_a_general_cost_gives_the_quadratic_solution():
    """Table 1's problem with its running and terminal cost moved into running_cost and
    terminal_cost (Q = 0, R = 0, S_f = 0, numerical derivatives) reaches the same solution."""
    quadratic = stationkeeping_problem()
    q, r = quadratic.Q, quadratic.R
    s_f, psi = quadratic.terminal_weight, quadratic.terminal_target
    x_d, u_d = np.array([0.0, 0.0, 1.0, 0.0]), 3.0

    def running(x, u, t):
        dx, du = x - x_d, u[:, 0] - u_d
        return 0.5 * np.einsum("ki,ij,kj->k", dx, q, dx) + 0.5 * r[0, 0] * du**2

    def terminal(x):
        miss = x - psi
        return 0.5 * np.einsum("ki,ij,kj->k", miss, s_f, miss)

    general = OptimalControlProblem(
        quadratic.dynamics, 4, 1, quadratic.horizon, np.zeros((4, 4)), 0.0,
        x_desired=x_d, u_desired=[u_d], running_cost=running, terminal_cost=terminal,
        jacobians=quadratic.jacobians, lagrangian_hessian=quadratic.lagrangian_hessian,
    )  # fmt: skip
    reference = solve_ocp(quadratic, STATIONKEEPING_X0, degree=30, tol=1e-12)
    ours = solve_ocp(general, STATIONKEEPING_X0, degree=30, tol=1e-12)
    assert reference.success and ours.success, ours.message
    assert ours.cost == pytest.approx(reference.cost, abs=1e-10)
    for name in ("x", "u", "lam"):
        np.testing.assert_allclose(getattr(ours, name), getattr(reference, name), atol=1e-8)


def test_analytic_and_numerical_derivatives_agree():
    """Complex step (the callables accept complex input) equals the analytic derivatives to
    rounding; central differences (a callable that rejects complex input) to their truncation
    and rounding error; and the solves agree."""
    rng = np.random.default_rng(3)
    x, u, t = rng.normal(size=(9, 1)), rng.normal(size=(9, 1)), np.zeros(9)
    analytic = cubic_problem(
        running_cost_derivatives=cubic_running_derivatives,
        terminal_cost_derivatives=cubic_terminal_derivatives,
    ).general_cost
    complex_step = cubic_problem().general_cost

    def real_only(x, u, t):
        if np.iscomplexobj(x) or np.iscomplexobj(u):
            raise TypeError("real input only")
        return cubic_running_cost(x, u, t)

    central = cubic_problem(running_cost=real_only).general_cost
    exact = analytic.running_at(x, u, t)
    for numerical, gradient_tol, hessian_tol in (
        (complex_step, 1e-14, 1e-8),
        (central, 1e-9, 1e-4),
    ):
        approx = numerical.running_at(x, u, t)
        for mine, truth in zip(approx.gradient, exact.gradient, strict=True):
            np.testing.assert_allclose(mine, truth, rtol=0, atol=gradient_tol)
        for mine, truth in zip(approx.hessians, exact.hessians, strict=True):
            np.testing.assert_allclose(mine, truth, rtol=0, atol=hessian_tol)
    for point in (np.array([0.3]), np.array([-1.2])):
        for mine, truth in zip(
            complex_step.terminal_at(point), analytic.terminal_at(point), strict=True
        ):
            np.testing.assert_allclose(mine, truth, rtol=0, atol=1e-8)
    solves = [
        solve_ocp(cubic_problem(**kwargs), [CUBIC_X0], degree=30, tol=1e-12)
        for kwargs in (
            {},
            dict(
                running_cost_derivatives=cubic_running_derivatives,
                terminal_cost_derivatives=cubic_terminal_derivatives,
            ),
        )
    ]
    assert all(s.success for s in solves)
    np.testing.assert_allclose(solves[0].u, solves[1].u, atol=1e-10)


def test_kernels_and_reference_agree_with_general_costs():
    results = [
        solve_ocp(cubic_problem(), [CUBIC_X0], degree=30, use_kernels=kernels, tol=1e-12)
        for kernels in (True, False)
    ]
    assert results[0].success and results[1].success
    assert results[0].iterations == results[1].iterations
    for name in ("x", "u", "lam"):
        np.testing.assert_allclose(
            getattr(results[0], name), getattr(results[1], name), rtol=0, atol=1e-12
        )


def test_control_bounds_with_a_general_cost():
    """With a bound that binds, the control is the projection of the unconstrained minimiser of
    H: u = clip(-lam, low, high) for this problem, at every node."""
    bounded = cubic_problem(control_bounds=(-0.5, np.inf))
    result = solve_ocp(bounded, [CUBIC_X0], degree=40, tol=1e-12)
    assert result.success, result.message
    assert result.active.any()
    np.testing.assert_allclose(result.u[:, 0], np.clip(-result.lam[:, 0], -0.5, None), atol=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        (dict(running_cost="x**2"), TypeError, "running_cost must be callable"),
        (dict(terminal_cost=3.0), TypeError, "terminal_cost must be callable"),
        (dict(running_cost_derivatives=1), TypeError, "running_cost_derivatives must be"),
        (dict(terminal_cost_derivatives=[]), TypeError, "terminal_cost_derivatives must be"),
    ],
)
def test_bad_cost_arguments_raise_at_construction(kwargs, error, match):
    with pytest.raises(error, match=match):
        cubic_problem(**kwargs)


def test_derivatives_without_their_cost_are_rejected():
    with pytest.raises(ValueError, match="running_cost_derivatives needs the running_cost"):
        OptimalControlProblem(
            cubic_dynamics, 1, 1, 1.0, 1.0, 1.0, running_cost_derivatives=cubic_running_derivatives
        )


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        (
            dict(running_cost=lambda x, u, t: 0.0),
            ValueError,
            "running_cost must return an array of shape",
        ),
        (
            dict(terminal_cost=lambda x: x),
            ValueError,
            "terminal_cost must return an array of shape",
        ),
        (
            dict(running_cost_derivatives=lambda x, u, t: (x, u)),
            TypeError,
            "running_cost_derivatives must return a tuple of 5",
        ),
        (
            dict(terminal_cost_derivatives=lambda x: (x[0], x)),
            ValueError,
            r"terminal_cost_derivatives\[0\] must return .*\(1, 1\)",
        ),
        (
            dict(running_cost=lambda x, u, t: np.zeros(len(t), dtype=complex)),
            TypeError,
            "running_cost must return a real array",
        ),
    ],
)
def test_bad_cost_outputs_are_reported_on_the_first_solve(kwargs, error, match):
    if "running_cost_derivatives" in kwargs:
        kwargs["terminal_cost_derivatives"] = cubic_terminal_derivatives
    with pytest.raises(error, match=match):
        solve_ocp(cubic_problem(**kwargs), [CUBIC_X0], degree=30)
