"""Compiled per-iteration work of the pseudospectral solver against its numpy reference.

The node-local elimination (:mod:`controllers.pseudospectral.elimination`), the condensed
assembly and back-substitution (``CondensedSystem._solve_numpy``) are the reference; the kernels
are scalar rewrites and must agree to rounding on fixed inputs. The condensed solve is also
checked against the uncondensed system of the same coefficients (a second method), and a whole
solve of Table 1's problem with kernels against one with the reference throughout. Runs also
under ``NUMBA_DISABLE_JIT=1``.
"""

import numpy as np
import pytest

from controllers.pseudospectral import elimination, kernels
from controllers.pseudospectral import solver as solver_module
from controllers.pseudospectral.condense import (
    CondensedCollocation,
    CondensedSystem,
    kinematic_pairs,
)
from controllers.pseudospectral.linear import ReusedLUSolver
from controllers.pseudospectral.nodes import differentiation_matrix, jgl_nodes
from controllers.tether import STATIONKEEPING_X0, stationkeeping_problem
from tether_env.physics import rigid_tether

RTOL = 1e-12


def _close(ours, theirs, rtol=RTOL):
    scale = np.max(np.abs(theirs)) + 1.0
    np.testing.assert_array_less(np.abs(np.asarray(ours) - theirs), rtol * scale)


def _iteration_inputs(k, n, m, seed, newton=True):
    """Random node-local data with a positive definite control Hessian."""
    rng = np.random.default_rng(seed)
    f, x, x_d = rng.normal(size=(3, k, n))
    a = rng.normal(size=(k, n, n))
    b = rng.normal(size=(k, n, m))
    u, u_d = rng.normal(size=(2, k, m))
    q = np.diag(rng.uniform(0.5, 2.0, n))
    cross = 0.1 * rng.normal(size=(n, m))
    r = np.eye(m) * 2.0 + 0.1 * np.ones((m, m))
    weight = np.block([[q.T, cross], [cross.T, r.T]])
    curvature = (np.zeros((0, 0, 0)),) * 3
    if newton:
        h_xx = rng.normal(size=(k, n, n))
        h_xx = 0.5 * (h_xx + h_xx.transpose(0, 2, 1))
        h_uu = 0.1 * np.eye(m) * rng.uniform(0.0, 1.0, (k, 1, 1))
        curvature = (h_xx, 0.1 * rng.normal(size=(k, n, m)), h_uu)
    return f, a, b, x, u, x_d, u_d, weight, q, cross, r, *curvature


@pytest.mark.parametrize("m", [1, 3])
@pytest.mark.parametrize("newton", [True, False])
def test_stationarity_terms_agree_with_the_reference(m, newton):
    args = _iteration_inputs(9, 4, m, seed=m, newton=newton)
    ours = kernels.stationarity_terms(*args)
    theirs = elimination.stationarity_terms(*args)
    assert ours[0] and theirs[0]
    for mine, reference in zip(ours[1:], theirs[1:], strict=True):
        assert mine.shape == reference.shape
        _close(mine, reference)


def test_a_control_hessian_that_is_not_positive_definite_is_reported():
    for m in (1, 2):
        args = list(_iteration_inputs(5, 3, m, seed=7))
        args[-1] = args[-1].copy()
        args[-1][2] = -5.0 * np.eye(m)  # G_uu = R + H_uu indefinite at node 2
        assert not kernels.stationarity_terms(*args)[0]
        assert not elimination.stationarity_terms(*args)[0]


def test_control_update_agrees_with_the_reference():
    rng = np.random.default_rng(11)
    k, n, m = 7, 4, 2
    u = rng.normal(size=(k, m))
    solved = rng.normal(size=(k, m, 2 * n + 1))
    lam_new, x_new, x = rng.normal(size=(3, k, n))
    ours = kernels.control_update(u, solved, lam_new, x_new, x)
    theirs = elimination.control_update(u, solved, lam_new, x_new, x)
    _close(ours[0], theirs[0])
    assert ours[1] == pytest.approx(theirs[1], rel=1e-14) and ours[2] and theirs[2]
    x_new[3, 1] = np.inf
    with np.errstate(invalid="ignore"):
        assert not kernels.control_update(u, solved, lam_new, x_new, x)[2]
        assert not elimination.control_update(u, solved, lam_new, x_new, x)[2]


def _layout_and_coefficients(pairs, seed, k=13):
    """A condensed layout on a Legendre grid and random node-local coefficients for it."""
    n = 4
    diff = differentiation_matrix(jgl_nodes(k - 1, 0.0, 0.0)) * (2.0 / 3.0)
    rng = np.random.default_rng(seed)
    a_tilde = rng.normal(size=(k, n, n))
    for p, v in pairs:  # the pairs' rows of A~ are unit rows, their W rows zero
        a_tilde[:, p] = 0.0
        a_tilde[:, p, v] = 1.0
    coupling = rng.normal(size=(k, n, n))
    coupling = coupling @ coupling.transpose(0, 2, 1)
    for p, _ in pairs:
        coupling[:, p] = 0.0
        coupling[:, :, p] = 0.0
    g_hat = rng.normal(size=(k, n, n))
    g_hat = g_hat + g_hat.transpose(0, 2, 1)
    rhs_x, rhs_lam = rng.normal(size=(2, k, n))
    layout = CondensedCollocation(diff, n, pairs)
    return layout, diff, (a_tilde, coupling, g_hat, rhs_x, rhs_lam), rng


@pytest.mark.parametrize("pairs", [((0, 1), (2, 3)), ((0, 1),), ()])
def test_condensed_solve_agrees_with_the_reference_and_the_full_system(pairs):
    layout, diff, coefficients, rng = _layout_and_coefficients(pairs, seed=len(pairs))
    terminal = np.diag(rng.uniform(0.0, 2.0, 4))
    terminal_rhs, x0 = rng.normal(size=(2, 4))
    ours = layout.bind(terminal, terminal_rhs, x0).solve(ReusedLUSolver(), *coefficients)
    reference = layout.bind(terminal, terminal_rhs, x0, use_kernels=False)
    assert isinstance(reference, CondensedSystem) and not reference.use_kernels
    theirs = reference.solve(ReusedLUSolver(), *coefficients)
    full = (
        CondensedCollocation(diff, 4, ())
        .bind(terminal, terminal_rhs, x0, use_kernels=False)
        .solve(ReusedLUSolver(), *coefficients)
    )
    for mine, reference_part, full_part in zip(ours, theirs, full, strict=True):
        _close(mine, reference_part)
        _close(mine, full_part, rtol=1e-10)  # another system, another rounding


def test_assembled_matrix_and_rhs_equal_the_reference_ones():
    layout, _, coefficients, rng = _layout_and_coefficients(((0, 1), (2, 3)), seed=5)
    system = layout.bind(np.eye(4), rng.normal(size=4), rng.normal(size=4))
    captured = []

    class Capture:
        def solve(self, matrix, rhs, overwrite_matrix=False):
            captured.append((matrix.copy(), rhs.copy()))
            return np.linalg.solve(matrix, rhs)

    system.solve(Capture(), *coefficients)
    system._solve_numpy(Capture(), *coefficients)
    (ours, our_rhs), (theirs, their_rhs) = captured
    _close(ours, theirs)
    _close(our_rhs, their_rhs)


def test_a_solve_with_kernels_has_the_reference_iterates(monkeypatch):
    problem = stationkeeping_problem()
    fast = solver_module.solve_ocp(problem, STATIONKEEPING_X0, degree=30)
    a, b = rigid_tether.jacobians(fast.x, fast.u)
    assert kinematic_pairs(a, b) == ((0, 1), (2, 3))  # the condensed kernels ran
    # The reference throughout: numpy callbacks, elimination and condensed solve.
    monkeypatch.setattr(CondensedSystem, "solve", CondensedSystem._solve_numpy)
    monkeypatch.setattr(solver_module, "kernels", elimination, raising=False)
    reference_callbacks = {
        "dynamics": lambda x, u, t=None: rigid_tether._dynamics_numpy(x, u),
        "jacobians": lambda x, u, t=None: rigid_tether._jacobians_numpy(x, u),
        "lagrangian_hessian": lambda x, u, t, lam: rigid_tether._lagrangian_hessian_numpy(
            x, u, lam
        ),
    }
    for name, function in reference_callbacks.items():
        monkeypatch.setattr(rigid_tether, name, function)
    slow = solver_module.solve_ocp(stationkeeping_problem(), STATIONKEEPING_X0, degree=30)
    assert fast.success and slow.success and fast.iterations == slow.iterations
    # The last steps are the size of the iterates' rounding, so they agree only absolutely.
    np.testing.assert_allclose(fast.step_norms, slow.step_norms, rtol=1e-9, atol=1e-12)
    for mine, theirs in ((fast.x, slow.x), (fast.u, slow.u), (fast.lam, slow.lam)):
        _close(mine, theirs, rtol=1e-12)
    assert fast.cost == pytest.approx(slow.cost, rel=1e-13)
