"""Compiled (numba) per-iteration work of the pseudospectral Newton / QL solver.

The steps of one iteration, each the scalar rewrite of a numpy reference that stays in place:

- :func:`stationarity_terms`: the node-local elimination of the control (the stationarity
  condition solved for u at every node), which gives A~, W, G^ and the right-hand sides of the
  collocated system (the reference is the loop body of
  :func:`controllers.pseudospectral.solver.solve_ocp`);
- the condensed assembly, the back-substitution and the kinematic pairs are in
  :mod:`controllers.pseudospectral.condense_kernels`;
- :func:`box_stationarity_terms`: the same with box bounds on the control, one semismooth
  Newton (active-set) iteration (reference:
  :func:`controllers.pseudospectral.elimination.box_stationarity_terms`);
- :func:`control_update`: the new controls and the step norm;
- the triangular solves with reused LU factors and the refinement around them are in
  :mod:`controllers.pseudospectral.linear_kernels`;

The LU factorisation of the condensed matrix is not here (LAPACK runs it near its rate, see
:mod:`controllers.pseudospectral.linear`). At the sizes of a receding-horizon solve (N ~ 30,
n ~ 4) the reference's cost is the number of numpy calls, the kernels' the arithmetic.
"""

import math

import numpy as np
from numba import njit

__all__ = [
    "box_stationarity_terms",
    "control_update",
    "stationarity_terms",
]

_JIT = {"cache": True, "error_model": "numpy"}  # IEEE results (inf, nan), no Python exceptions


@njit(**_JIT)
def _cholesky(g, work):
    """Lower Cholesky factor of the symmetric ``g`` (m, m) into ``work``; False unless positive
    definite (a NaN fails too, as LAPACK's dpotrf does)."""
    m = g.shape[0]
    for j in range(m):
        d = g[j, j]
        for p in range(j):
            d -= work[j, p] * work[j, p]
        if not d > 0.0:
            return False
        d = math.sqrt(d)
        work[j, j] = d
        for i in range(j + 1, m):
            s = g[i, j]
            for p in range(j):
                s -= work[i, p] * work[j, p]
            work[i, j] = s / d
    return True


@njit(**_JIT)
def _cholesky_solve(chol, column):
    """``column`` (m,) overwritten by (L Lᵀ)⁻¹ column."""
    m = chol.shape[0]
    for i in range(m):
        s = column[i]
        for p in range(i):
            s -= chol[i, p] * column[p]
        column[i] = s / chol[i, i]
    for i in range(m - 1, -1, -1):
        s = column[i]
        for p in range(i + 1, m):
            s -= chol[p, i] * column[p]
        column[i] = s / chol[i, i]


@njit(**_JIT)
def _node_cost_terms(
    node, x, u, x_desired, u_desired, weight, cross, r, h_xu, h_uu, newton,
    deviation, gradient, g_xu, g_uu,
):  # fmt: skip
    """At one node: the deviation [dx, du], the running cost's gradient [dx, du] @ weight, and
    the Hamiltonian's blocks G_xu and G_uu (with the dynamics' curvature for Newton), written
    into the work arrays."""
    n, m = x.shape[1], u.shape[1]
    for i in range(n):
        deviation[i] = x[node, i] - x_desired[node, i]
    for i in range(m):
        deviation[n + i] = u[node, i] - u_desired[node, i]
    for j in range(n + m):
        s = 0.0
        for i in range(n + m):
            s += deviation[i] * weight[i, j]
        gradient[j] = s
    for i in range(n):
        for j in range(m):
            g_xu[i, j] = cross[i, j] + h_xu[node, i, j] if newton else cross[i, j]
    for i in range(m):
        for j in range(m):
            g_uu[i, j] = r[i, j] + h_uu[node, i, j] if newton else r[i, j]


@njit(**_JIT)
def _solve_columns(chol, b_node, g_xu, r_u, solved_node, column):
    """solved_node = G_uu⁻¹ [Bᵀ, G_xuᵀ, r_u] column by column, G_uu = chol cholᵀ."""
    n, m = g_xu.shape
    for c in range(2 * n + 1):
        for i in range(m):
            if c < n:
                column[i] = b_node[c, i]
            elif c < 2 * n:
                column[i] = g_xu[c - n, i]
            else:
                column[i] = r_u[i]
        _cholesky_solve(chol, column)
        for i in range(m):
            solved_node[i, c] = column[i]


@njit(**_JIT)
def _node_system(
    node, a, x, q, h_xx, newton, b_node, g_xu, f_node, r_x, solved,
    a_tilde, w, g_hat, rhs_x, rhs_lam,
):  # fmt: skip
    """One node's A~, W, G^ and right-hand sides from ``solved`` and the products [B; G_xu]
    solved (B, G_xu, f and r_x those of the free controls with the fixed ones' moves in them)."""
    n, m = g_xu.shape
    for i in range(n):
        ax = 0.0
        gx = 0.0
        for j in range(n):
            bw = 0.0
            bg = 0.0
            gg = 0.0
            for p in range(m):
                bw += b_node[i, p] * solved[node, p, j]
                bg += b_node[i, p] * solved[node, p, n + j]
                gg += g_xu[i, p] * solved[node, p, n + j]
            w[node, i, j] = bw
            a_tilde[node, i, j] = a[node, i, j] - bg
            g_xx = q[i, j] + h_xx[node, i, j] if newton else q[i, j]
            g_hat[node, i, j] = g_xx - gg
            ax += a_tilde[node, i, j] * x[node, j]
            gx += g_hat[node, i, j] * x[node, j]
        br = 0.0
        gr = 0.0
        for p in range(m):
            br += b_node[i, p] * solved[node, p, 2 * n]
            gr += g_xu[i, p] * solved[node, p, 2 * n]
        rhs_x[node, i] = f_node[i] - ax - br
        rhs_lam[node, i] = gx + gr - r_x[i]


@njit(**_JIT)
def stationarity_terms(f, a, b, x, u, x_desired, u_desired, weight, q, cross, r, h_xx, h_xu, h_uu):
    """Node-local elimination of the control: the coefficients of the collocated system.

    Parameters
    ----------
    f, a, b : ndarray (K, n), (K, n, n), (K, n, m)
        Dynamics and Jacobians at the iterate.
    x, u, x_desired, u_desired : ndarray (K, n), (K, m), (K, n), (K, m)
        Iterate and references.
    weight : ndarray (n + m, n + m)
        [[Qᵀ, N], [Nᵀ, Rᵀ]]: the gradient of the running cost is [dx, du] @ weight.
    q, cross, r : ndarray (n, n), (n, m), (m, m)
        Running-cost blocks Q, N, R.
    h_xx, h_xu, h_uu : ndarray (K, n, n), (K, n, m), (K, m, m), or with K = 0
        Curvature of the dynamics (Newton); K = 0 drops it (the paper's iteration).

    Returns
    -------
    ok : bool
        False when a control Hessian G_uu is not positive definite (the other outputs are then
        undefined).
    a_tilde, w, g_hat : ndarray (K, n, n)
        A - B G_uu⁻¹ G_xuᵀ, B G_uu⁻¹ Bᵀ, G_xx - G_xu G_uu⁻¹ G_xuᵀ.
    rhs_x, rhs_lam : ndarray (K, n)
        c and d of the collocated equations.
    solved : ndarray (K, m, 2n + 1)
        G_uu⁻¹ [Bᵀ, G_xuᵀ, r_u], for :func:`control_update`.
    """
    k, n = x.shape
    m = u.shape[1]
    newton = h_xx.shape[0] > 0
    a_tilde = np.empty((k, n, n))
    w = np.empty((k, n, n))
    g_hat = np.empty((k, n, n))
    rhs_x = np.empty((k, n))
    rhs_lam = np.empty((k, n))
    solved = np.empty((k, m, 2 * n + 1))
    deviation = np.empty(n + m)
    gradient = np.empty(n + m)
    g_xu = np.empty((n, m))
    g_uu = np.empty((m, m))
    chol = np.zeros((m, m))
    column = np.empty(m)
    for node in range(k):
        _node_cost_terms(
            node, x, u, x_desired, u_desired, weight, cross, r, h_xu, h_uu, newton,
            deviation, gradient, g_xu, g_uu,
        )  # fmt: skip
        # solved = G_uu⁻¹ [Bᵀ, G_xuᵀ, r_u]; m = 1 divides, as the reference does.
        if m == 1:
            if not g_uu[0, 0] > 0.0:
                return False, a_tilde, w, g_hat, rhs_x, rhs_lam, solved
            for i in range(n):
                solved[node, 0, i] = b[node, i, 0] / g_uu[0, 0]
                solved[node, 0, n + i] = g_xu[i, 0] / g_uu[0, 0]
            solved[node, 0, 2 * n] = gradient[n] / g_uu[0, 0]
        else:
            if not _cholesky(g_uu, chol):
                return False, a_tilde, w, g_hat, rhs_x, rhs_lam, solved
            _solve_columns(chol, b[node], g_xu, gradient[n:], solved[node], column)
        # products = [B; G_xu] solved; A~, W, G^ and the right-hand sides from it.
        _node_system(
            node, a, x, q, h_xx, newton, b[node], g_xu, f[node], gradient[:n], solved,
            a_tilde, w, g_hat, rhs_x, rhs_lam,
        )  # fmt: skip
    return True, a_tilde, w, g_hat, rhs_x, rhs_lam, solved


@njit(**_JIT)
def box_stationarity_terms(
    f, a, b, x, u, lam, x_desired, u_desired, weight, q, cross, r, h_xx, h_xu, h_uu, low, high
):
    """:func:`stationarity_terms` of a semismooth Newton iteration with low <= u <= high.

    ``lam`` (K, n) are the costates of the iterate, ``low`` and ``high`` (m,) the bounds; the
    other parameters and the first seven returns are those of :func:`stationarity_terms`, the
    eighth is ``active`` (K, m) int8: +1 at the upper bound, -1 at the lower, 0 free. A
    component is active when its trial u_i - H_u,i / G_uu,ii is outside its bounds; it is then
    fixed there (change δ_i, a constant of the system) and the free components are eliminated
    with it fixed. ``ok`` is False when a diagonal entry of G_uu or the free block is not
    positive definite.
    """
    k, n = x.shape
    m = u.shape[1]
    newton = h_xx.shape[0] > 0
    a_tilde = np.empty((k, n, n))
    w = np.empty((k, n, n))
    g_hat = np.empty((k, n, n))
    rhs_x = np.empty((k, n))
    rhs_lam = np.empty((k, n))
    solved = np.empty((k, m, 2 * n + 1))
    active = np.zeros((k, m), dtype=np.int8)
    deviation = np.empty(n + m)
    gradient = np.empty(n + m)
    g_xu = np.empty((n, m))
    g_uu = np.empty((m, m))
    b_free = np.empty((n, m))
    g_xu_free = np.empty((n, m))
    g_uu_free = np.empty((m, m))
    r_u_free = np.empty(m)
    f_fixed = np.empty(n)
    r_x_fixed = np.empty(n)
    delta = np.empty(m)
    chol = np.zeros((m, m))
    column = np.empty(m)
    for node in range(k):
        _node_cost_terms(
            node, x, u, x_desired, u_desired, weight, cross, r, h_xu, h_uu, newton,
            deviation, gradient, g_xu, g_uu,
        )  # fmt: skip
        # The active set from the trial point of the projection.
        for i in range(m):
            if not g_uu[i, i] > 0.0:
                return False, a_tilde, w, g_hat, rhs_x, rhs_lam, solved, active
            h_u = gradient[n + i]
            for j in range(n):
                h_u += b[node, j, i] * lam[node, j]
            trial = u[node, i] - h_u / g_uu[i, i]
            delta[i] = 0.0
            if trial > high[i]:
                active[node, i] = 1
                delta[i] = high[i] - u[node, i]
            elif trial < low[i]:
                active[node, i] = -1
                delta[i] = low[i] - u[node, i]
        # The system with the active components fixed: their columns of B and G_xu dropped,
        # their rows of G_uu the identity, their moves delta in the constant terms.
        for i in range(n):
            fi = f[node, i]
            ri = gradient[i]
            for p in range(m):
                fi += b[node, i, p] * delta[p]
                ri += g_xu[i, p] * delta[p]
                free = active[node, p] == 0
                b_free[i, p] = b[node, i, p] if free else 0.0
                g_xu_free[i, p] = g_xu[i, p] if free else 0.0
            f_fixed[i] = fi
            r_x_fixed[i] = ri
        for i in range(m):
            if active[node, i] == 0:
                s = gradient[n + i]
                for p in range(m):
                    s += g_uu[i, p] * delta[p]
                r_u_free[i] = s
                for p in range(m):
                    g_uu_free[i, p] = g_uu[i, p] if active[node, p] == 0 else 0.0
            else:
                r_u_free[i] = -delta[i]
                for p in range(m):
                    g_uu_free[i, p] = 1.0 if p == i else 0.0
        if not _cholesky(g_uu_free, chol):
            return False, a_tilde, w, g_hat, rhs_x, rhs_lam, solved, active
        _solve_columns(chol, b_free, g_xu_free, r_u_free, solved[node], column)
        _node_system(
            node, a, x, q, h_xx, newton, b_free, g_xu_free, f_fixed, r_x_fixed, solved,
            a_tilde, w, g_hat, rhs_x, rhs_lam,
        )  # fmt: skip
    return True, a_tilde, w, g_hat, rhs_x, rhs_lam, solved, active


@njit(**_JIT)
def control_update(u, solved, lam_new, x_new, x):
    """u - G_uu⁻¹ (Bᵀ lam_new + G_xuᵀ (x_new - x) + r_u) and the L2 norm of x_new - x.

    Returns ``(u_new, step, finite)``; ``finite`` is False when x_new, lam_new or u_new holds a
    NaN or an infinity.
    """
    k, m = u.shape
    n = x.shape[1]
    u_new = np.empty((k, m))
    total = 0.0
    squares = 0.0
    for node in range(k):
        for i in range(m):
            s = 0.0
            for j in range(n):
                s += solved[node, i, j] * lam_new[node, j]
            for j in range(n):
                s += solved[node, i, n + j] * (x_new[node, j] - x[node, j])
            s += solved[node, i, 2 * n]
            u_new[node, i] = u[node, i] - s
            total += u_new[node, i]
        for j in range(n):
            change = x_new[node, j] - x[node, j]
            squares += change * change
            total += x_new[node, j] + lam_new[node, j]
    return u_new, math.sqrt(squares), math.isfinite(total)
