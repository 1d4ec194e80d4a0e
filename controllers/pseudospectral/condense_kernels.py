"""Compiled (numba) work of the kinematic condensation of the collocated system.

- :func:`assemble` and :func:`back_substitute`: the condensed assembly and the recovery of the
  eliminated unknowns (reference: :meth:`CondensedSystem._solve_numpy
  <controllers.pseudospectral.condense.CondensedSystem>`);
- :func:`kinematic_candidates` and :func:`pairs_hold`: the kinematic pairs of the Jacobians and
  the test that they still hold (reference: the numpy code of
  :mod:`controllers.pseudospectral.condense`).
"""

import numpy as np
from numba import njit

__all__ = ["assemble", "back_substitute", "kinematic_candidates", "pairs_hold"]

_JIT = {"cache": True, "error_model": "numpy"}  # IEEE results (inf, nan), no Python exceptions


@njit(**_JIT)
def _copy_into(source, at, part):
    flat = part.ravel()
    for i in range(flat.size):
        source[at + i] = flat[i]
    return at + flat.size


@njit(**_JIT)
def _gather(local, gather, sign, a_tilde, w, g_hat, rhs_x, rhs_lam, constants):
    """local.flat[i] = source[gather[i]] * sign[i], source = [A~, W, G^, c, d, constants]."""
    size = a_tilde.size + w.size + g_hat.size + rhs_x.size + rhs_lam.size
    source = np.empty(size + constants.size)
    at = _copy_into(source, 0, a_tilde)
    at = _copy_into(source, at, w)
    at = _copy_into(source, at, g_hat)
    at = _copy_into(source, at, rhs_x)
    at = _copy_into(source, at, rhs_lam)
    _copy_into(source, at, constants)
    flat = local.ravel()  # a view: local is C-contiguous
    for i in range(gather.size):
        flat[i] = source[gather[i]] * sign[i]


@njit(**_JIT)
def _local_schur(local, s, q, r):
    """Node by node: right = Lambda [L_EY | I | 0 | r_E] and the kept rows minus L_YE times it,
    schur = [L_YY - L_YE Lambda L_EY | -L_YE Lambda | I | rhs]; and the varying part of
    Lambda, lam_x = -C S (K, q, q)."""
    k = local.shape[0]
    q2 = 2 * q
    width = r + q2 + r + 1
    right = np.empty((k, q2, width))
    schur = np.empty((k, r, width))
    lam_x = np.empty((k, q, q))
    for node in range(k):
        for a in range(q):
            for b in range(q):
                lam_x[node, a, b] = -local[node, r + q + a, width + b] * s[node]
        for c in range(width):
            for e in range(q):
                right[node, e, c] = s[node] * local[node, r + e, c]
            for e in range(q):
                t = 0.0
                for f in range(q):
                    t += lam_x[node, e, f] * local[node, r + f, c]
                right[node, q + e, c] = t + local[node, r + q + e, c]
        for i in range(r):
            for c in range(width):
                t = 0.0
                for e in range(q2):
                    t += local[node, i, width + e] * right[node, e, c]
                schur[node, i, c] = local[node, i, c] - t
    return right, schur, lam_x


@njit(**_JIT)
def _fill_matrix(schur, right, d_blocks, q, r):
    """The constant part, the row scaling (- L_YE Lambda G_EY) and the node-local terms, then
    the column scaling (- G_YE Lambda L_EY) of the condensed matrix."""
    k = schur.shape[0]
    q2 = 2 * q
    matrix = np.empty((r * k, r * k))
    for node in range(k):
        for i in range(r):
            row = matrix[node * r + i]
            for c in range(r):
                unit = schur[node, i, r + q2 + c]
                block = d_blocks[q2 + c, node]
                if c < q2:
                    coupling = schur[node, i, r + c]
                    along = d_blocks[c, node]
                    for col in range(k):
                        row[c * k + col] = coupling * along[col] + unit * block[col]
                else:
                    for col in range(k):
                        row[c * k + col] = unit * block[col]
                row[c * k + node] += schur[node, i, c]
            if i < q2:
                along = d_blocks[i, node]
                for c in range(r):
                    for col in range(k):
                        row[c * k + col] -= along[col] * right[col, i, c]
    return matrix


@njit(**_JIT)
def _subtract_triple(matrix, lam_x, d_x, d_lam, q, r):
    """- G_YE Lambda G_EY for the varying part of Lambda: D_lam diag(-C S) D_x, one product
    for the q² pairs (a BLAS call: the only O(q² K³) term)."""
    k = lam_x.shape[0]
    coupled = np.empty((k, q * q * k))
    for node in range(k):
        for ab in range(q * q):
            scale = lam_x[node, ab // q, ab % q]
            for col in range(k):
                coupled[node, ab * k + col] = scale * d_x[node, col]
    triple = np.dot(d_lam, coupled)
    for i in range(k):
        for a in range(q):
            row = matrix[i * r + q + a]
            for b in range(q):
                for col in range(k):
                    row[b * k + col] -= triple[i, (a * q + b) * k + col]


@njit(**_JIT)
def _reduced_rhs(schur, right, d_blocks, q, r):
    """Right-hand side of the condensed system: the local Schur rhs minus D times Lambda r_E."""
    k, width = schur.shape[0], schur.shape[2]
    rhs = np.empty(r * k)
    for node in range(k):
        for i in range(r):
            value = schur[node, i, width - 1]
            if i < 2 * q:
                t = 0.0
                for col in range(k):
                    t += d_blocks[i, node, col] * right[col, i, width - 1]
                value -= t
            rhs[node * r + i] = value
    return rhs


@njit(**_JIT)
def assemble(a_tilde, w, g_hat, rhs_x, rhs_lam, constants, gather, sign, shape, d_blocks, s):
    """Condensed matrix and right-hand side of one iteration, and what back-substitution needs.

    Parameters
    ----------
    a_tilde, w, g_hat, rhs_x, rhs_lam : ndarray
        The node-local coefficients (see :func:`stationarity_terms`).
    constants, gather, sign : ndarray
        Boundary data and the gather index of a
        :class:`~controllers.pseudospectral.condense.CondensedCollocation`.
    shape : ndarray of int (4,)
        (K, n, q, r): nodes, states, kinematic pairs, kept unknowns per node.
    d_blocks : ndarray (2q + r + 2, K, K)
        The coupling matrices d_stack[e] (e < 2q), the constant diagonal block of each kept
        component, then D_x and D_lam.
    s : ndarray (K,)
        S: +1 at node 0, -1 elsewhere.

    Returns
    -------
    matrix : ndarray (r K, r K)
        Rows node-major, columns component-major.
    rhs : ndarray (r K,)
    right : ndarray (K, 2q, 2r + 2q + 1)
        Lambda [L_EY | I | 0 | r_E] node by node.
    """
    k, n, q, r = shape[0], shape[1], shape[2], shape[3]
    local = np.empty((k, 2 * n, 2 * r + 4 * q + 1))
    _gather(local, gather, sign, a_tilde, w, g_hat, rhs_x, rhs_lam, constants)
    right, schur, lam_x = _local_schur(local, s, q, r)
    matrix = _fill_matrix(schur, right, d_blocks, q, r)
    if q:
        _subtract_triple(matrix, lam_x, d_blocks[2 * q + r], d_blocks[2 * q + r + 1], q, r)
    return matrix, _reduced_rhs(schur, right, d_blocks, q, r), right


@njit(**_JIT)
def back_substitute(solution, right, d_blocks, inverse_unk, n):
    """Nodal states and costates (K, n), (K, n) from the kept unknowns ``solution`` (r K,).

    ``right`` and ``d_blocks`` are those of :func:`assemble`; ``inverse_unk`` maps each
    original unknown (x: 0..n-1, lam: n..2n-1) to its permuted position.
    """
    k, q2 = right.shape[0], right.shape[1]
    r = 2 * n - q2
    width = right.shape[2]
    values = np.empty((k, r + q2))
    for node in range(k):
        for c in range(r):
            values[node, c] = solution[c * k + node]
    coupled = np.empty(q2)
    for node in range(k):
        for c in range(q2):
            t = 0.0
            for col in range(k):
                t += d_blocks[c, node, col] * values[col, c]
            coupled[c] = t
        for e in range(q2):
            t = 0.0
            for c in range(r):
                t += right[node, e, c] * values[node, c]
            for c in range(q2):
                t += right[node, e, r + c] * coupled[c]
            values[node, r + e] = right[node, e, width - 1] - t
    x = np.empty((k, n))
    lam = np.empty((k, n))
    for node in range(k):
        for j in range(n):
            x[node, j] = values[node, inverse_unk[j]]
            lam[node, j] = values[node, inverse_unk[n + j]]
    return x, lam


# -- iterative refinement with reused LU factors (reference: ReusedLUSolver._refine) ----------


@njit(**_JIT)
def kinematic_candidates(a, b):
    """For each state p, the v with A[:, p, :] = e_v and B[:, p, :] = 0 at every node, else -1.

    Parameters
    ----------
    a, b : ndarray (K, n, n), (K, n, m)
        The Jacobians at the nodes.
    """
    k, n, m = b.shape
    velocity = np.full(n, -1, dtype=np.int64)
    for p in range(n):
        found = -1
        kinematic = True
        for j in range(n):
            ones = True
            zeros = True
            for node in range(k):
                value = a[node, p, j]
                ones = ones and value == 1.0
                zeros = zeros and value == 0.0
            if ones:
                kinematic = kinematic and found < 0
                found = j
            elif not zeros:
                kinematic = False
        for node in range(k):
            for j in range(m):
                kinematic = kinematic and b[node, p, j] == 0.0
        if kinematic and found >= 0:
            velocity[p] = found
    return velocity


@njit(**_JIT)
def pairs_hold(a, b, positions, velocities):
    """Whether A[:, p, :] = e_v and B[:, p, :] = 0 at every node for every pair (p, v)."""
    k, n, m = b.shape
    for pair in range(positions.shape[0]):
        p, v = positions[pair], velocities[pair]
        for node in range(k):
            for j in range(n):
                if a[node, p, j] != (1.0 if j == v else 0.0):
                    return False
            for j in range(m):
                if b[node, p, j] != 0.0:
                    return False
    return True
