"""Compiled triangular solves, iterative refinement and kinematic tests of the solver against
their references.

``lu_solve_transposed`` is checked against LAPACK's ``dgetrs`` on the same factors and against a
direct solve; ``refine`` against ``ReusedLUSolver._refine`` (the numpy / LAPACK reference) on the
same reused factors, with the same accept / refactor decision and the same sweep count; the
kinematic-pair kernels against their numpy references, also on NaN and complex input. A warm
re-solve with the compiled refinement against one on the reference path. Runs also under
``NUMBA_DISABLE_JIT=1``.
"""

import numpy as np
import pytest
from scipy.linalg import lapack

from controllers.pseudospectral import condense_kernels, linear_kernels, solve_ocp
from controllers.pseudospectral.condense import (
    CondensedCollocation,
    _kinematic_candidates_numpy,
    kinematic_pairs,
)
from controllers.pseudospectral.linear import INVERSE_AFTER, ReusedLUSolver
from controllers.pseudospectral.nodes import differentiation_matrix, jgl_nodes
from controllers.tether import STATIONKEEPING_X0, stationkeeping_problem

RTOL = 1e-12
NO_INVERSE = np.zeros((0, 0))


def _system(n, seed, perturbation):
    """A well-conditioned matrix whose LU needs row interchanges, a nearby one and a
    right-hand side."""
    rng = np.random.default_rng(seed)
    dominant = rng.normal(size=(n, n)) + 3.0 * np.sqrt(n) * np.eye(n)
    matrix = dominant[rng.permutation(n)]
    nearby = matrix + perturbation * rng.normal(size=(n, n))
    return matrix, nearby, rng.normal(size=n)


@pytest.mark.parametrize("n", [1, 5, 37])
def test_lu_solve_transposed_equals_dgetrs_on_the_same_factors(n):
    matrix, _, rhs = _system(n, seed=n, perturbation=0.0)
    lu, piv, info = lapack.dgetrf(matrix.T)
    assert info == 0 and (n == 1 or np.any(piv != np.arange(n)))  # pivoting is exercised
    ours = np.empty(n)
    linear_kernels.lu_solve_transposed(np.ascontiguousarray(lu), piv, rhs, ours)
    theirs, _ = lapack.dgetrs(lu, piv, rhs, trans=1)
    scale = np.abs(theirs).max()
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=RTOL * scale)
    np.testing.assert_allclose(matrix @ ours, rhs, rtol=0, atol=1e-12 * np.abs(rhs).max() * n)


@pytest.mark.parametrize(("perturbation", "accepted"), [(1e-3, True), (1e-6, True), (5.0, False)])
def test_refine_takes_the_reference_decision_with_the_same_sweeps(perturbation, accepted):
    matrix, nearby, rhs = _system(40, seed=7, perturbation=perturbation)
    reference = ReusedLUSolver(use_kernels=False)
    reference.solve(matrix, rhs)  # factors of the first matrix
    theirs = reference._refine(nearby, rhs)
    ok, ours, sweeps = linear_kernels.refine(
        np.ascontiguousarray(reference._lu),
        reference._piv,
        NO_INVERSE,
        nearby,
        rhs,
        6,
        64 * np.finfo(float).eps,
    )
    assert ok == accepted == (theirs is not None)
    assert sweeps == reference.refinement_sweeps
    if accepted:
        assert sweeps > 0
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=RTOL * np.abs(theirs).max())
        direct = np.linalg.solve(nearby, rhs)
        np.testing.assert_allclose(ours, direct, rtol=0, atol=1e-12 * np.abs(direct).max())


def test_refine_rejects_non_finite_right_hand_sides_like_the_reference():
    matrix, nearby, rhs = _system(12, seed=3, perturbation=1e-4)
    rhs[4] = np.nan
    reference = ReusedLUSolver(use_kernels=False)
    reference.solve(matrix, np.ones(12))
    ok, _, _ = linear_kernels.refine(
        np.ascontiguousarray(reference._lu), reference._piv, NO_INVERSE, nearby, rhs, 6, 1e-14
    )
    assert not ok and reference._refine(nearby, rhs) is None


def test_solver_counters_and_answers_agree_on_both_paths():
    matrix, nearby, rhs = _system(60, seed=11, perturbation=1e-4)
    solvers = {kernels_: ReusedLUSolver(use_kernels=kernels_) for kernels_ in (True, False)}
    answers = {k: [s.solve(matrix, rhs), s.solve(nearby, rhs)] for k, s in solvers.items()}
    for first, second in zip(answers[True], answers[False], strict=True):
        np.testing.assert_allclose(first, second, rtol=0, atol=RTOL * np.abs(second).max())
    for name in ("factorizations", "refinement_sweeps", "solves"):
        assert getattr(solvers[True], name) == getattr(solvers[False], name)
    assert solvers[True].factorizations == 1 and solvers[True].refinement_sweeps > 0


def _jacobians(k, n, m, pairs, seed):
    rng = np.random.default_rng(seed)
    a, b = rng.normal(size=(k, n, n)), rng.normal(size=(k, n, m))
    for p, v in pairs:
        a[:, p] = 0.0
        a[:, p, v] = 1.0
        b[:, p] = 0.0
    return a, b


@pytest.mark.parametrize(
    "pairs", [((0, 1), (2, 3)), ((0, 1),), ((3, 0),), ()]
)  # fmt: skip
def test_kinematic_candidates_agree_with_the_reference(pairs):
    a, b = _jacobians(7, 4, 2, pairs, seed=len(pairs))
    ours = condense_kernels.kinematic_candidates(a, b)
    np.testing.assert_array_equal(ours, _kinematic_candidates_numpy(a, b))
    for p, v in pairs:
        assert ours[p] == v
    a[3, pairs[0][0] if pairs else 0, 2] = np.nan  # a NaN breaks a pair, in both
    np.testing.assert_array_equal(
        condense_kernels.kinematic_candidates(a, b), _kinematic_candidates_numpy(a, b)
    )


def test_a_row_with_two_unit_entries_or_a_control_is_no_pair_in_either():
    a, b = _jacobians(5, 4, 1, ((0, 1),), seed=2)
    a[:, 2] = 0.0
    a[:, 2, 0] = a[:, 2, 3] = 1.0  # two unit entries: not a kinematic row
    b[1, 0, 0] = 1e-300  # the control enters, barely
    for candidates in (
        condense_kernels.kinematic_candidates(a, b),
        _kinematic_candidates_numpy(a, b),
    ):
        np.testing.assert_array_equal(candidates, [-1, -1, -1, -1])
    assert kinematic_pairs(a, b) == ()
    assert kinematic_pairs(a.astype(complex), b) == ()  # complex input: no pairs, no kernel


@pytest.mark.parametrize("pairs", [((0, 1), (2, 3)), ((1, 0),)])
def test_pairs_hold_agrees_with_the_reference(pairs):
    a, b = _jacobians(6, 4, 2, pairs, seed=9)
    layout = CondensedCollocation(differentiation_matrix(jgl_nodes(5)), 4, pairs)
    assert layout.holds(a, b) and layout._holds_numpy(a, b)
    p, v = pairs[-1]
    for broken in ("a", "b", "nan"):
        a2, b2 = a.copy(), b.copy()
        if broken == "a":
            a2[2, p, v] = 1.0 + 1e-15
        elif broken == "b":
            b2[4, p, 1] = -1e-300
        else:
            a2[0, p, (v + 1) % 4] = np.nan
        assert not layout.holds(a2, b2) and not layout._holds_numpy(a2, b2)


def test_warm_re_solve_with_compiled_refinement_matches_the_reference_path():
    problem = stationkeeping_problem()
    results = {}
    for use_kernels in (True, False):
        cold = solve_ocp(problem, STATIONKEEPING_X0, degree=30, use_kernels=use_kernels)
        assert cold.linear_solver.use_kernels == use_kernels
        shifted = cold.interpolate(0.01)[0]
        warm = solve_ocp(problem, shifted, t0=0.01, degree=30, guess=cold, use_kernels=use_kernels)
        assert warm.linear_solver.refinement_sweeps > 0  # the warm solve refined
        results[use_kernels] = (cold, warm)
    for ours, theirs in zip(results[True], results[False], strict=True):
        assert ours.success and theirs.success
        assert ours.iterations == theirs.iterations
        for name in ("x", "u", "lam"):
            mine, reference = getattr(ours, name), getattr(theirs, name)
            np.testing.assert_allclose(
                mine, reference, rtol=0, atol=RTOL * (np.abs(reference).max() + 1.0)
            )
        assert ours.cost == pytest.approx(theirs.cost, rel=RTOL)


def test_factors_reused_often_get_their_inverse_and_answers_stay_direct():
    matrix, _, _ = _system(50, seed=13, perturbation=0.0)
    rng = np.random.default_rng(14)
    solver = ReusedLUSolver()
    solver.solve(matrix, rng.normal(size=50))
    for k in range(INVERSE_AFTER + 3):
        nearby = matrix + 1e-5 * rng.normal(size=(50, 50))
        rhs = rng.normal(size=50)
        z = solver.solve(nearby, rhs)
        direct = np.linalg.solve(nearby, rhs)
        np.testing.assert_allclose(z, direct, rtol=0, atol=1e-12 * np.abs(direct).max())
        assert (solver._inverse.size > 0) == (k >= INVERSE_AFTER)
    assert solver.factorizations == 1
    np.testing.assert_allclose(solver._inverse @ matrix, np.eye(50), rtol=0, atol=1e-12)
    far = rng.normal(size=(50, 50)) + 20.0 * np.eye(50)
    solver.solve(far, rhs)  # refactored: the inverse of the old factors is dropped
    assert solver.factorizations == 2 and solver._inverse.size == 0


def test_refine_with_the_inverse_agrees_with_the_triangular_solves():
    matrix, nearby, rhs = _system(40, seed=21, perturbation=1e-4)
    lu, piv, _ = lapack.dgetrf(matrix.T)
    inverse = np.ascontiguousarray(lapack.dgetri(lu, piv)[0].T)
    tol = 64 * np.finfo(float).eps
    by_inverse = linear_kernels.refine(np.ascontiguousarray(lu), piv, inverse, nearby, rhs, 6, tol)
    by_factors = linear_kernels.refine(
        np.ascontiguousarray(lu), piv, NO_INVERSE, nearby, rhs, 6, tol
    )
    assert by_inverse[0] and by_factors[0]
    assert abs(by_inverse[2] - by_factors[2]) <= 1
    np.testing.assert_allclose(
        by_inverse[1], by_factors[1], rtol=0, atol=RTOL * np.abs(by_factors[1]).max()
    )
