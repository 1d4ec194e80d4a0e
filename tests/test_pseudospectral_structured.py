"""The condensed (kinematic-pair) linear solve and LU reuse against dense direct solves."""

import numpy as np
import pytest

from controllers.pseudospectral import OptimalControlProblem, solve_ocp, solver
from controllers.pseudospectral.condense import CondensedCollocation, kinematic_pairs
from controllers.pseudospectral.linear import ReusedLUSolver, SingularMatrixError
from controllers.pseudospectral.nodes import differentiation_matrix, jgl_nodes
from controllers.tether import STATIONKEEPING_X0, stationkeeping_problem


def dense_collocation_system(diff, a_tilde, coupling, g_hat, rhs_x, rhs_lam, x0, block, target):
    """The uncondensed system (matrix, rhs), assembled entry by entry, node-major."""
    k, n = rhs_x.shape
    size = n * k
    matrix = np.zeros((2 * size, 2 * size))
    for i in range(k):
        for j in range(k):
            for c in range(n):
                matrix[i * n + c, j * n + c] = diff[i, j]
                matrix[size + i * n + c, size + j * n + c] = diff[i, j]
        rows, lams = slice(i * n, (i + 1) * n), slice(size + i * n, size + (i + 1) * n)
        matrix[rows, rows] -= a_tilde[i]
        matrix[rows, lams] += coupling[i]
        matrix[lams, rows] += g_hat[i]
        matrix[lams, lams] += a_tilde[i].T
    rhs = np.concatenate([rhs_x.ravel(), rhs_lam.ravel()])
    matrix[:n] = 0.0
    matrix[:n, :n] = np.eye(n)
    rhs[:n] = x0
    matrix[-n:] = 0.0
    matrix[-n:, -n:] = np.eye(n)
    matrix[-n:, size - n : size] = -block
    rhs[-n:] = target
    return matrix, rhs


def random_iteration_data(rng, n, m, pairs, degree=14, horizon=2.5):
    """Random Jacobians with the given kinematic pairs and the blocks one iteration builds."""
    k = degree + 1
    # Moderate sizes keep the random systems well conditioned (cond ~ 1e3), so that the
    # forward error of any backward-stable solve is ~1e-13.
    a = 0.5 * rng.normal(size=(k, n, n))
    b = 0.5 * rng.normal(size=(k, n, m))
    for p, v in pairs:
        a[:, p] = 0.0
        a[:, p, v] = 1.0
        b[:, p] = 0.0
    g_uu = np.eye(m) + 0.2 * rng.normal(size=(m, m))
    g_uu = g_uu @ g_uu.T
    g_xu = 0.5 * rng.normal(size=(k, n, m))
    inv = np.linalg.inv(g_uu)
    a_tilde = a - b @ inv @ np.swapaxes(g_xu, 1, 2)
    coupling = b @ inv @ np.swapaxes(b, 1, 2)
    g_hat = 0.3 * rng.normal(size=(k, n, n))
    g_hat = g_hat + np.swapaxes(g_hat, 1, 2)
    block = rng.normal(size=(n, n))
    diff = differentiation_matrix(jgl_nodes(degree)) * (2.0 / horizon)
    return dict(
        a=a,
        b=b,
        diff=diff,
        blocks=(a_tilde, coupling, g_hat, rng.normal(size=(k, n)), rng.normal(size=(k, n))),
        boundary=(block @ block.T, rng.normal(size=n), rng.normal(size=n)),
    )


@pytest.mark.parametrize(
    "n,m,pairs,expected",
    [
        (4, 1, [(0, 1), (2, 3)], ((0, 1), (2, 3))),  # the tether: theta' = omega, Lambda' = nu
        (5, 2, [(0, 3), (1, 4)], ((0, 3), (1, 4))),  # two pairs and one other state
        (5, 2, [(4, 0)], ((4, 0),)),  # a pair against the index order
        (3, 1, [(0, 1), (1, 2)], ((0, 1),)),  # a chain keeps positions and velocities apart
        (6, 2, [(0, 1), (2, 3), (4, 5)], ((0, 1), (2, 3), (4, 5))),
        (4, 2, [], ()),  # no kinematic structure: the full system
    ],
)
def test_condensed_solve_equals_the_dense_solve(n, m, pairs, expected):
    rng = np.random.default_rng(n * 10 + m + len(pairs))
    data = random_iteration_data(rng, n, m, pairs)
    found = kinematic_pairs(data["a"], data["b"])
    assert found == expected
    layout = CondensedCollocation(data["diff"], n, found)
    assert layout.size == 2 * (n - len(found)) * data["diff"].shape[0]
    block, target, x0 = data["boundary"]
    x, lam = layout.bind(block, target, x0).solve(ReusedLUSolver(), *data["blocks"])
    matrix, rhs = dense_collocation_system(data["diff"], *data["blocks"], x0, block, target)
    z = np.concatenate([x.ravel(), lam.ravel()])
    backward = np.abs(matrix @ z - rhs).max() / (
        np.abs(matrix).sum(axis=1).max() * np.abs(z).max() + np.abs(rhs).max()
    )
    assert backward < 1e-13  # solves the uncondensed system to rounding
    z_ref = np.linalg.solve(matrix, rhs)
    np.testing.assert_allclose(z, z_ref, rtol=0, atol=1e-12 * np.abs(z_ref).max())


def test_pairs_need_exact_unit_rows_and_no_control():
    rng = np.random.default_rng(3)
    data = random_iteration_data(rng, 4, 1, [(0, 1), (2, 3)])
    a, b = data["a"].copy(), data["b"].copy()
    a[5, 0, 2] = 1e-14  # one entry off the unit row at one node
    b[7, 2, 0] = 0.5  # the control enters the rate of Lambda
    assert kinematic_pairs(a, data["b"]) == ((2, 3),)
    assert kinematic_pairs(data["a"], b) == ((0, 1),)
    layout = CondensedCollocation(data["diff"], 4, ((0, 1), (2, 3)))
    assert layout.holds(data["a"], data["b"])
    assert not layout.holds(a, data["b"]) and not layout.holds(data["a"], b)


def test_reused_factors_give_the_direct_solution():
    rng = np.random.default_rng(4)
    matrix = rng.normal(size=(60, 60)) + 8.0 * np.eye(60)
    rhs = rng.normal(size=60)
    lu = ReusedLUSolver()
    first = lu.solve(matrix, rhs)
    nearby = matrix + 1e-4 * rng.normal(size=(60, 60))
    second = lu.solve(nearby, rhs)
    assert lu.factorizations == 1 and lu.refinement_sweeps > 0  # refined, not refactored
    np.testing.assert_allclose(first, np.linalg.solve(matrix, rhs), rtol=0, atol=1e-12)
    np.testing.assert_allclose(second, np.linalg.solve(nearby, rhs), rtol=0, atol=1e-12)
    far = rng.normal(size=(60, 60)) + 8.0 * np.eye(60)
    np.testing.assert_allclose(lu.solve(far, rhs), np.linalg.solve(far, rhs), rtol=0, atol=1e-12)
    assert lu.factorizations == 2  # the old factors were useless there
    with pytest.raises(SingularMatrixError):
        ReusedLUSolver().solve(np.zeros((3, 3)), np.ones(3))


def without_condensing(monkeypatch):
    monkeypatch.setattr(solver, "kinematic_pairs", lambda a, b: ())


@pytest.mark.parametrize("method", ["newton", "ql"])
def test_condensed_iterates_equal_the_full_system_iterates(method, monkeypatch):
    problem = stationkeeping_problem()
    condensed = solve_ocp(problem, STATIONKEEPING_X0, degree=30, method=method)
    without_condensing(monkeypatch)
    full = solve_ocp(problem, STATIONKEEPING_X0, degree=30, method=method)
    assert condensed.linear_solver._lu.shape == (124, 124)
    assert full.linear_solver._lu.shape == (248, 248)
    assert condensed.iterations == full.iterations
    np.testing.assert_allclose(condensed.step_norms, full.step_norms, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(condensed.x, full.x, atol=1e-11)
    np.testing.assert_allclose(condensed.lam, full.lam, atol=1e-9)
    np.testing.assert_allclose(condensed.u, full.u, atol=1e-10)


def test_structure_lost_during_the_iteration_falls_back(monkeypatch):
    """x_0' = x_1 (1 + x_0^2) is kinematic at the guess x = 0 only."""

    def dynamics(x, u, t):
        return np.stack([x[:, 1] * (1.0 + x[:, 0] ** 2), -x[:, 0] + u[:, 0]], axis=1)

    problem = OptimalControlProblem(dynamics, 2, 1, 2.0, np.eye(2), 0.5, terminal_weight=3.0)
    x0 = np.array([0.8, -0.2])
    guess = (np.zeros(2), np.zeros(1))
    layouts = []
    original = solver._condensed
    monkeypatch.setattr(
        solver, "_condensed", lambda *key: layouts.append(key[-1]) or original(*key)
    )
    result = solve_ocp(problem, x0, degree=20, guess=guess, tol=1e-12)
    assert layouts[0] == ((0, 1),) and layouts[-1] == ()
    monkeypatch.setattr(solver, "kinematic_pairs", lambda a, b: ())
    reference = solve_ocp(problem, x0, degree=20, guess=guess, tol=1e-12)
    assert result.success and reference.success
    np.testing.assert_allclose(result.x, reference.x, atol=1e-10)
    np.testing.assert_allclose(result.u, reference.u, atol=1e-10)
