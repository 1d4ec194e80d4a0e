"""The quasi-linearization / Newton solver against independent references."""

import numpy as np
import pytest
from scipy.integrate import solve_bvp, solve_ivp

from controllers.numdiff import jacobian
from controllers.pseudospectral import OptimalControlProblem, solve_ocp
from controllers.tether import STATIONKEEPING_X0, stationkeeping_problem
from tether_env.physics import rigid_tether

# --- Table 1 of Williams (stationkeeping) --------------------------------------------------------
PAPER_PROPOSED = {30: 11.0275088, 40: 11.0310676, 50: 11.0311297, 60: 11.0311276}
TRUE_OPTIMUM = 11.0311206720  # boundary-value solve of the continuous necessary conditions
N20_DISCRETE_OPTIMUM = 10.92199779


@pytest.mark.parametrize("degree", sorted(PAPER_PROPOSED))
def test_paper_convention_reproduces_table1(degree):
    result = solve_ocp(
        stationkeeping_problem(),
        STATIONKEEPING_X0,
        degree=degree,
        method="ql",
        terminal_costate="paper",
    )
    assert result.success, result.message
    assert result.cost == pytest.approx(PAPER_PROPOSED[degree], abs=2e-7)


@pytest.mark.parametrize("method", ["ql", "newton"])
def test_exact_terminal_condition_converges_to_the_true_optimum(method):
    costs = [
        solve_ocp(stationkeeping_problem(), STATIONKEEPING_X0, degree=d, method=method).cost
        for d in (40, 60, 80)
    ]
    assert abs(costs[-1] - TRUE_OPTIMUM) < 1e-8
    errors = np.abs(np.array(costs) - TRUE_OPTIMUM)
    assert errors[0] > errors[1] > errors[2]  # spectral convergence, monotone here


def test_newton_converges_at_n20_where_the_paper_iteration_fails():
    problem = stationkeeping_problem()
    newton = solve_ocp(problem, STATIONKEEPING_X0, degree=20, method="newton")
    assert newton.success, newton.message
    assert newton.cost == pytest.approx(N20_DISCRETE_OPTIMUM, abs=1e-8)
    assert newton.iterations <= 10
    ql = solve_ocp(problem, STATIONKEEPING_X0, degree=20, method="ql")
    assert not ql.success
    assert ql.status == 4 and "unresolved" in ql.message
    assert ql.cost > 15.0  # the spurious fixed point (J ~ 20.7), not the optimum


def test_newton_converges_quadratically_and_ql_linearly():
    problem = stationkeeping_problem()
    newton = solve_ocp(problem, STATIONKEEPING_X0, degree=40, method="newton")
    ql = solve_ocp(problem, STATIONKEEPING_X0, degree=40, method="ql")
    assert newton.cost == pytest.approx(ql.cost, abs=1e-9)
    assert newton.iterations < ql.iterations
    steps = newton.step_norms
    # In the quadratic regime each step is about the square of the previous one.
    assert steps[-1] < 1e-3 * steps[-2]
    ratios = ql.step_norms[5:-1] / ql.step_norms[4:-2]
    assert np.all(ratios > 0.1)


# --- Linear-quadratic: one linear solve is the answer; Riccati as the reference --------------
def test_linear_quadratic_problem_matches_riccati_solution():
    a = np.array([[0.0, 1.0, 0.0], [-2.0, -0.3, 1.0], [0.5, 0.0, -1.0]])
    b = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]])
    q = np.diag([2.0, 1.0, 0.5])
    r = np.array([[1.0, 0.2], [0.2, 0.5]])
    s = np.diag([3.0, 0.0, 1.0])
    horizon, x0 = 3.0, np.array([1.0, -0.5, 0.8])

    problem = OptimalControlProblem(
        lambda x, u, t: x @ a.T + u @ b.T,
        3,
        2,
        horizon,
        q,
        r,
        terminal_weight=s,
        jacobians=lambda x, u, t: (
            np.broadcast_to(a, (len(x), 3, 3)),
            np.broadcast_to(b, (len(x), 3, 2)),
        ),
    )
    result = solve_ocp(problem, x0, degree=40, method="newton")
    assert result.success
    assert result.step_norms[1] < 1e-12  # the first solve was already the answer

    r_inv = np.linalg.inv(r)

    def riccati(t, p_flat):
        p = p_flat.reshape(3, 3)
        return -(a.T @ p + p @ a - p @ b @ r_inv @ b.T @ p + q).ravel()

    back = solve_ivp(riccati, (horizon, 0.0), s.ravel(), rtol=1e-12, atol=1e-12, dense_output=True)

    def closed_loop(t, x):
        p = back.sol(t).reshape(3, 3)
        return (a - b @ r_inv @ b.T @ p) @ x

    fwd = solve_ivp(closed_loop, (0.0, horizon), x0, rtol=1e-12, atol=1e-12, dense_output=True)
    assert result.cost == pytest.approx(0.5 * x0 @ back.sol(0.0).reshape(3, 3) @ x0, rel=1e-9)
    for k, tk in enumerate(result.t):
        p = back.sol(tk).reshape(3, 3)
        x = fwd.sol(tk)
        np.testing.assert_allclose(result.x[k], x, atol=1e-8)
        np.testing.assert_allclose(result.lam[k], p @ x, atol=1e-8)
        np.testing.assert_allclose(result.u[k], -r_inv @ b.T @ p @ x, atol=1e-8)


# --- A general nonlinear problem against scipy's solve_bvp on the optimality conditions ------
def general_problem(horizon=2.0):
    """n = 3, m = 2, nonzero cross weight, time-varying x_d, p = 2 < n terminal rows."""

    def f(x, u, t):
        return np.stack(
            [
                x[:, 1],
                -np.sin(x[:, 0]) - 0.2 * x[:, 1] + u[:, 0] + 0.3 * x[:, 2] * u[:, 1],
                -x[:, 2] + u[:, 1] + 0.1 * x[:, 0] ** 2,
            ],
            axis=1,
        )

    q = np.diag([4.0, 1.0, 2.0])
    r = np.array([[1.0, 0.1], [0.1, 2.0]])
    cross = np.array([[0.3, 0.0], [0.0, 0.2], [0.1, -0.2]])
    m_f = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    s_f = np.diag([5.0, 2.0])
    psi = np.array([0.2, -0.1])

    def x_desired(t):
        t = np.atleast_1d(t)
        return np.stack([0.3 * np.sin(t), 0.3 * np.cos(t), 0.1 * t], axis=1)

    problem = OptimalControlProblem(
        f,
        3,
        2,
        horizon,
        q,
        r,
        cross_weight=cross,
        terminal_weight=s_f,
        terminal_map=m_f,
        terminal_target=psi,
        x_desired=x_desired,
        u_desired=[0.1, -0.2],
    )
    return problem


def bvp_reference(problem, x0):
    """Solve the optimality conditions of the same problem with solve_bvp."""
    q, r, cross = problem.Q, problem.R, problem.cross_weight
    m_f, s_f, psi = problem.terminal_map, problem.terminal_weight, problem.terminal_target
    n, m = 3, 2

    def control(x, lam, t):
        xs, ls = x.T, lam.T
        # u enters f bilinearly with x_3 only: B depends on x, not on u (control-affine).
        _, b = problem.jacobians(xs, np.zeros((len(t), m)), t)
        rhs = np.einsum("kij,ki->kj", b, ls) + (xs - problem.x_desired(t)) @ cross
        u = problem.u_desired(t) - np.linalg.solve(r, rhs.T).T
        a, _ = problem.jacobians(xs, u, t)
        return u, a, b

    def odes(t, y):
        x, lam = y[:n], y[n:]
        u, a, _ = control(x, lam, t)
        xs = x.T
        xdot = problem.dynamics(xs, u, t)
        dx = xs - problem.x_desired(t)
        du = u - problem.u_desired(t)
        lamdot = -(dx @ q.T + du @ cross.T + np.einsum("kij,ki->kj", a, lam.T))
        return np.concatenate([xdot.T, lamdot.T])

    def bc(ya, yb):
        return np.concatenate([ya[:n] - x0, yb[n:] - m_f.T @ s_f @ (m_f @ yb[:n] - psi)])

    t = np.linspace(0, problem.horizon, 50)
    sol = solve_bvp(odes, bc, t, np.zeros((2 * n, t.size)), tol=1e-10, max_nodes=100000)
    assert sol.success, sol.message
    return sol, control


@pytest.mark.parametrize("method", ["newton", "ql"])
def test_general_problem_matches_solve_bvp(method):
    problem = general_problem()
    x0 = np.array([0.5, -0.3, 0.2])
    result = solve_ocp(problem, x0, degree=30, method=method, tol=1e-12)
    assert result.success, result.message
    sol, control = bvp_reference(problem, x0)
    y = sol.sol(result.t)
    np.testing.assert_allclose(result.x, y[:3].T, atol=1e-7)
    np.testing.assert_allclose(result.lam, y[3:].T, atol=1e-7)
    u_ref, _, _ = control(y[:3], y[3:], result.t)
    np.testing.assert_allclose(result.u, u_ref, atol=1e-7)
    # Interpolation between the nodes agrees as well.
    t_mid = np.linspace(0, problem.horizon, 37)
    x_mid, u_mid = result.interpolate(t_mid)
    np.testing.assert_allclose(x_mid, sol.sol(t_mid)[:3].T, atol=1e-6)


def test_numerical_jacobians_and_hessian_match_analytic():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(7, 4)) * [0.5, 0.3, 0.2, 0.1] + [0, 0, 1, 0]
    u = rng.normal(size=(7, 1))
    t = np.zeros(7)
    a, b = rigid_tether.jacobians(x, u)
    numeric = OptimalControlProblem(rigid_tether.dynamics, 4, 1, 1.0, np.eye(4), 1.0)
    a_num, b_num = numeric.jacobians(x, u, t)
    np.testing.assert_allclose(a_num, a, atol=1e-12)
    np.testing.assert_allclose(b_num, b, atol=1e-12)
    central = jacobian(
        lambda z: rigid_tether.dynamics(z[:, :4], z[:, 4:]), np.hstack([x, u]), method="central"
    )
    np.testing.assert_allclose(central[:, :, :4], a, atol=1e-8)

    lam = rng.normal(size=(7, 4))
    analytic = OptimalControlProblem(
        rigid_tether.dynamics, 4, 1, 1.0, np.eye(4), 1.0, jacobians=rigid_tether.jacobians
    )
    h_exact = analytic.lagrangian_hessian(x, u, t, lam)
    h_numeric = numeric.lagrangian_hessian(x, u, t, lam)
    for exact, approx in zip(h_exact, h_numeric, strict=True):
        np.testing.assert_allclose(approx, exact, atol=1e-6)
    for exact, closed_form in zip(
        h_exact, rigid_tether.lagrangian_hessian(x, u, t, lam), strict=True
    ):
        np.testing.assert_allclose(closed_form, exact, atol=1e-12)
    # Independent check of one entry: d2(lam . f)/d theta^2 from the closed form of eq. (28).
    th, lm = x[:, 0], x[:, 2]
    expected = lam[:, 1] * 12 * np.sin(th) * np.cos(th) - lam[:, 3] * 6 * lm * np.cos(2 * th)
    np.testing.assert_allclose(h_exact[0][:, 0, 0], expected, atol=1e-12)


# --- Failure is never silent --------------------------------------------------------------------
def test_iteration_cap_is_reported():
    result = solve_ocp(
        stationkeeping_problem(), STATIONKEEPING_X0, degree=30, method="ql", max_iter=3
    )
    assert not result.success and result.status == 1 and result.iterations == 3


def test_non_finite_dynamics_are_reported():
    def bad(x, u, t):
        out = rigid_tether.dynamics(x, u, t)
        out[3] = np.nan
        return out

    problem = OptimalControlProblem(
        bad, 4, 1, 2.0, np.eye(4), 1.0, x_desired=[0, 0, 1, 0], jacobians=rigid_tether.jacobians
    )
    result = solve_ocp(problem, [0, 0, 1, 0], degree=10)
    assert not result.success and result.status == 2 and "NaN" in result.message


def test_warm_start_from_a_shifted_solution_converges_fast_to_the_same_answer():
    problem = stationkeeping_problem()
    first = solve_ocp(problem, STATIONKEEPING_X0, degree=30)
    x_next = first.interpolate(0.01)[0]
    warm = solve_ocp(problem, x_next, t0=0.01, degree=30, guess=first)
    cold = solve_ocp(problem, x_next, t0=0.01, degree=30)
    assert warm.success and cold.success
    assert warm.iterations < cold.iterations
    np.testing.assert_allclose(warm.x, cold.x, atol=1e-7)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(Q=np.ones((3, 3))), "Q must have shape"),
        (dict(Q=np.diag([1.0, -1.0, 1.0, 1.0])), "Q must be positive semidefinite"),
        (dict(Q=np.triu(np.ones((4, 4)))), "Q must be symmetric"),
        (dict(R=0.0), "R must be positive definite"),
        (dict(R=np.nan), "R contains NaN"),
        (dict(terminal_weight=-np.eye(4)), "terminal_weight must be positive semidefinite"),
        (dict(terminal_map=np.ones((5, 4))), "terminal_map"),
        (dict(terminal_target=[1.0, 2.0]), "terminal_target"),
        (dict(x_desired=[0.0, 1.0]), "x_desired"),
        (dict(horizon=0.0), "horizon"),
    ],
)
def test_bad_problem_data_raises(kwargs, match):
    args = dict(
        dynamics=rigid_tether.dynamics, n_states=4, n_controls=1, horizon=1.0, Q=np.eye(4), R=1.0
    )
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        OptimalControlProblem(**args)


@pytest.mark.parametrize(
    "x0,kwargs,match",
    [
        ([0, 0, 1], {}, "x0 must have shape"),
        ([0, np.inf, 1, 0], {}, "x0 contains NaN"),
        ([0, 0, 1, 0], dict(degree=1), "degree"),
        ([0, 0, 1, 0], dict(alpha=-1.0), "alpha"),
        ([0, 0, 1, 0], dict(method="sqp"), "method"),
        ([0, 0, 1, 0], dict(terminal_costate="half"), "terminal_costate"),
    ],
)
def test_bad_solver_input_raises(x0, kwargs, match):
    with pytest.raises(ValueError, match=match):
        solve_ocp(stationkeeping_problem(), x0, **kwargs)


def test_casadi_lgl_peer_reproduces_the_papers_npsol_column():
    pytest.importorskip("casadi")
    from controllers.peers.casadi_lgl import solve_lgl_ipopt
    from controllers.tether import rigid_dynamics_casadi

    npsol = {20: 11.0382090, 30: 11.0312212}
    for degree, expected in npsol.items():
        peer = solve_lgl_ipopt(
            stationkeeping_problem(), rigid_dynamics_casadi, STATIONKEEPING_X0, degree
        )
        assert peer.success, peer.status
        assert peer.cost == pytest.approx(expected, abs=3e-7)


def test_divergence_is_reported():
    # Two orbits of open-loop-unstable retrieval from a constant guess: plain Newton's steps blow
    # up (the line search stops them instead: tests/test_globalisation.py).
    from controllers.tether import retrieval_problem

    problem = retrieval_problem(horizon=4 * np.pi)
    result = solve_ocp(problem, [0, 0, 1, 0], degree=60, globalisation="none")
    assert not result.success and result.status == 3 and "diverging" in result.message
