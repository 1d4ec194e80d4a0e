"""Compiled (numba) triangular solves with reused LU factors and the iterative refinement
around them (reference: ``ReusedLUSolver._refine`` in :mod:`controllers.pseudospectral.linear`).

A warm Newton iteration runs several triangular solves with one right-hand side each, and
LAPACK's ``dgetrs`` through scipy costs several times their arithmetic at n ~ 100.
"""

import numpy as np
from numba import njit

__all__ = ["lu_solve_transposed", "refine"]

_JIT = {"cache": True, "error_model": "numpy"}  # IEEE results (inf, nan), no Python exceptions


@njit(**_JIT)
def lu_solve_transposed(factors, piv, rhs, out):
    """``out`` = z with M z = rhs, from LAPACK's ``dgetrf`` factors of Mᵀ (what
    ``dgetrs(lu, piv, rhs, trans=1)`` computes).

    Both triangular solves run column by column (axpy form): with the factors C-ordered, the
    column of Uᵀ or Lᵀ each step needs is a contiguous row, and the updates are independent,
    so the loops vectorise without reordering any sum.

    Parameters
    ----------
    factors : ndarray (n, n), C-ordered
        dgetrf's ``lu`` of Mᵀ = P L U, copied to C order: U on and above the diagonal, L
        (unit diagonal) below it.
    piv : ndarray (n,)
        dgetrf's 0-based pivot indices.
    rhs, out : ndarray (n,)
    """
    n = rhs.shape[0]
    for k in range(n):
        out[k] = rhs[k]
    for i in range(n):  # Uᵀ y = rhs; column i of Uᵀ is row i of U
        y = out[i] / factors[i, i]
        out[i] = y
        row = factors[i]
        for k in range(i + 1, n):
            out[k] -= row[k] * y
    for i in range(n - 1, -1, -1):  # Lᵀ w = y; column i of Lᵀ is row i of L
        w = out[i]
        row = factors[i]
        for k in range(i):
            out[k] -= row[k] * w
    for i in range(n - 1, -1, -1):  # z = P w: the interchanges in reverse order
        p = piv[i]
        if p != i:
            out[i], out[p] = out[p], out[i]


@njit(**_JIT)
def _max_abs(v):
    """max |v| (NaN when an entry is NaN, as numpy's max)."""
    size = 0.0
    for i in range(v.shape[0]):
        magnitude = abs(v[i])
        if magnitude > size or magnitude != magnitude:
            size = magnitude
    return size


@njit(**_JIT)
def _row_sum_norm(matrix):
    """max_i sum_j |matrix[i, j]|, the infinity norm (four partial sums per row: a single
    running sum is bound by the latency of the addition)."""
    norm = 0.0
    columns = matrix.shape[1]
    for i in range(matrix.shape[0]):
        row = matrix[i]
        s0 = s1 = s2 = s3 = 0.0
        j = 0
        while j + 3 < columns:
            s0 += abs(row[j])
            s1 += abs(row[j + 1])
            s2 += abs(row[j + 2])
            s3 += abs(row[j + 3])
            j += 4
        while j < columns:
            s0 += abs(row[j])
            j += 1
        total = (s0 + s1) + (s2 + s3)
        if total > norm or total != total:
            norm = total
    return norm


@njit(**_JIT)
def _precondition(factors, piv, inverse, vector, out):
    """``out`` = M_old⁻¹ vector: by the explicit inverse when there is one (one BLAS product),
    else by the triangular solves with the factors."""
    if inverse.shape[0] == 0:
        lu_solve_transposed(factors, piv, vector, out)
    else:
        out[:] = inverse @ vector


@njit(**_JIT)
def refine(factors, piv, inverse, matrix, rhs, max_sweeps, backward_tol):
    """Iterative refinement of ``matrix z = rhs`` preconditioned by the factors of an earlier
    matrix: the rule of ``ReusedLUSolver._refine`` (:mod:`controllers.pseudospectral.linear`,
    its reference) in one call.

    Parameters
    ----------
    factors, piv
        As :func:`lu_solve_transposed`.
    inverse : ndarray (n, n) or (0, 0)
        The earlier matrix's explicit inverse (C-ordered), which replaces the triangular
        solves when given; (0, 0) for none.
    matrix : ndarray (n, n)
    rhs : ndarray (n,)
    max_sweeps : int
    backward_tol : float

    Returns
    -------
    (ok, z, sweeps)
        ``ok`` False when refinement would not reach the backward error within the sweeps
        (the caller factors afresh); ``sweeps`` counts the corrections applied either way.
    """
    n = rhs.shape[0]
    z = np.empty(n)
    _precondition(factors, piv, inverse, rhs, z)
    correction = np.empty(n)
    rhs_norm = _max_abs(rhs)
    matrix_norm = -1.0
    previous = rhs_norm  # the residual of z = 0
    sweeps = 0
    while True:
        residual = rhs - matrix @ z  # BLAS, as the reference
        size = _max_abs(residual)
        if size <= backward_tol * rhs_norm:
            return True, z, sweeps
        contraction = size / previous
        if not contraction < 0.5 or sweeps == max_sweeps:
            return False, z, sweeps
        if matrix_norm < 0.0:
            matrix_norm = _row_sum_norm(matrix)
        target = backward_tol * (matrix_norm * _max_abs(z) + rhs_norm)
        if size <= target:
            return True, z, sweeps
        if size * contraction ** (max_sweeps - sweeps) > target:
            return False, z, sweeps
        previous = size
        sweeps += 1
        _precondition(factors, piv, inverse, residual, correction)
        for i in range(n):
            z[i] += correction[i]


# -- kinematic structure of the Jacobians (reference: condense.kinematic_pairs and holds) ------
