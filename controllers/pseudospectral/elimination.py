"""Node-local elimination of the control in one Newton / QL iteration (numpy reference).

At every node the stationarity condition H_u = 0 is linear in the control's change, so the
control is eliminated node by node before the collocated system for states and costates is
assembled:

    solved = G_uu⁻¹ [Bᵀ, G_xuᵀ, r_u],
    A~ = A - B G_uu⁻¹ G_xuᵀ,  W = B G_uu⁻¹ Bᵀ,  G^ = G_xx - G_xu G_uu⁻¹ G_xuᵀ,

and after the solve u = u - G_uu⁻¹ (Bᵀ lam_new + G_xuᵀ (x_new - x) + r_u). These functions are
the reference of the compiled :mod:`controllers.pseudospectral.kernels`, with the same
signatures; they take any dtype (complex included).

With box bounds on the control (:func:`box_stationarity_terms`) the elimination is that of one
semismooth Newton (primal-dual active-set) iteration: a component whose projected trial
u_i - H_u,i / G_uu,ii lies outside its bounds is active, fixed at the bound it crosses (its
change δ_i = bound - u_i is a constant of the linear system), and the free components are
eliminated as above from the stationarity condition with the active ones fixed.
"""

import math

import numpy as np

__all__ = [
    "box_stationarity_terms",
    "control_update",
    "positive_definite_solve",
    "stationarity_terms",
]


def positive_definite_solve(matrices, rhs):
    """matrices^-1 rhs for a batch of symmetric matrices; None if one is not positive definite."""
    if matrices.shape[-1] == 1:
        return rhs / matrices if np.all(matrices > 0.0) else None
    try:
        np.linalg.cholesky(matrices)
    except np.linalg.LinAlgError:
        return None
    return np.linalg.solve(matrices, rhs)


def _cost_terms(x, u, x_desired, u_desired, weight, q, cross, r, h_xx, h_xu, h_uu):
    """The running cost's gradient split into (r_x, r_u), and the Hamiltonian's blocks G_xx,
    G_xu, G_uu at every node (with the dynamics' curvature for Newton)."""
    k, n = x.shape
    m = u.shape[1]
    gradient = np.concatenate([x - x_desired, u - u_desired], axis=1) @ weight
    r_x, r_u = gradient[:, :n], gradient[:, n:]
    if h_xx.shape[0]:
        g_xx, g_xu, g_uu = q + h_xx, cross + h_xu, r + h_uu
    else:
        g_xx = np.broadcast_to(q, (k, n, n))
        g_xu = np.broadcast_to(cross, (k, n, m))
        g_uu = np.broadcast_to(r, (k, m, m))
    return r_x, r_u, g_xx, g_xu, g_uu


def stationarity_terms(f, a, b, x, u, x_desired, u_desired, weight, q, cross, r, h_xx, h_xu, h_uu):
    """The coefficients of the collocated system of one iteration.

    Parameters and returns as :func:`controllers.pseudospectral.kernels.stationarity_terms`:
    ``weight`` is [[Qᵀ, N], [Nᵀ, Rᵀ]], ``h_*`` the curvature blocks (K = 0 leading size for the
    paper's iteration), and the result is ``(ok, a_tilde, w, g_hat, rhs_x, rhs_lam, solved)``
    with ``ok`` False (and the rest None) when a G_uu is not positive definite.
    """
    n = x.shape[1]
    r_x, r_u, g_xx, g_xu, g_uu = _cost_terms(
        x, u, x_desired, u_desired, weight, q, cross, r, h_xx, h_xu, h_uu
    )
    stacked = np.concatenate([np.swapaxes(b, 1, 2), np.swapaxes(g_xu, 1, 2), r_u[:, :, None]], 2)
    solved = positive_definite_solve(g_uu, stacked)
    if solved is None:
        return False, None, None, None, None, None, None
    products = np.concatenate([b, g_xu], axis=1) @ solved
    a_tilde = a - products[:, :n, n : 2 * n]
    g_hat = g_xx - products[:, n:, n : 2 * n]
    rhs_x = f - (a_tilde @ x[:, :, None])[:, :, 0] - products[:, :n, 2 * n]
    rhs_lam = (g_hat @ x[:, :, None])[:, :, 0] + products[:, n:, 2 * n] - r_x
    return True, a_tilde, products[:, :n, :n], g_hat, rhs_x, rhs_lam, solved


def box_stationarity_terms(
    f, a, b, x, u, lam, x_desired, u_desired, weight, q, cross, r, h_xx, h_xu, h_uu, low, high
):
    """:func:`stationarity_terms` of a semismooth Newton iteration with low <= u <= high.

    ``lam`` (K, n) are the costates of the iterate and ``low``, ``high`` (m,) the bounds; the
    other parameters are those of :func:`stationarity_terms`. Returns
    ``(ok, a_tilde, w, g_hat, rhs_x, rhs_lam, solved, active)``: ``active`` (K, m) int8 is
    +1 where a component is fixed at its upper bound, -1 at its lower bound, 0 where it is free,
    and the rows of ``solved`` of an active component are [0, 0, -δ] (so that
    :func:`control_update` moves it onto the bound). ``ok`` is False when a diagonal entry of a
    G_uu, or the block of the free components, is not positive definite.
    """
    k, n = x.shape
    m = u.shape[1]
    r_x, r_u, g_xx, g_xu, g_uu = _cost_terms(
        x, u, x_desired, u_desired, weight, q, cross, r, h_xx, h_xu, h_uu
    )
    diagonal = np.diagonal(g_uu, axis1=1, axis2=2)
    if not np.all(diagonal > 0.0):
        return (False,) + (None,) * 7
    # H_u at the iterate and the trial point of the projection (the unconstrained minimiser
    # for a diagonal G_uu).
    trial = u - (r_u + np.einsum("kim,ki->km", b, lam)) / diagonal
    active = np.where(trial > high, 1, np.where(trial < low, -1, 0)).astype(np.int8)
    delta = np.where(active > 0, high - u, np.where(active < 0, low - u, 0.0))
    free = (active == 0).astype(float)
    b_free = b * free[:, None, :]
    g_xu_free = g_xu * free[:, None, :]
    g_uu_free = g_uu * free[:, :, None] * free[:, None, :] + np.einsum(
        "ki,ij->kij", 1.0 - free, np.eye(m)
    )
    shift = (g_uu @ delta[:, :, None])[:, :, 0]  # G_FA δ_A on the free rows
    r_u_free = (r_u + shift) * free - delta * (1.0 - free)
    f_fixed = f + (b @ delta[:, :, None])[:, :, 0]
    r_x_fixed = r_x + (g_xu @ delta[:, :, None])[:, :, 0]
    stacked = np.concatenate(
        [np.swapaxes(b_free, 1, 2), np.swapaxes(g_xu_free, 1, 2), r_u_free[:, :, None]], 2
    )
    solved = positive_definite_solve(g_uu_free, stacked)
    if solved is None:
        return (False,) + (None,) * 7
    products = np.concatenate([b_free, g_xu_free], axis=1) @ solved
    a_tilde = a - products[:, :n, n : 2 * n]
    g_hat = g_xx - products[:, n:, n : 2 * n]
    rhs_x = f_fixed - (a_tilde @ x[:, :, None])[:, :, 0] - products[:, :n, 2 * n]
    rhs_lam = (g_hat @ x[:, :, None])[:, :, 0] + products[:, n:, 2 * n] - r_x_fixed
    return True, a_tilde, products[:, :n, :n], g_hat, rhs_x, rhs_lam, solved, active


def control_update(u, solved, lam_new, x_new, x):
    """(u_new, step, finite): the new controls, the L2 norm of x_new - x, and whether x_new,
    lam_new and u_new are all finite."""
    change = x_new - x
    ones = np.ones((x.shape[0], 1))
    u_new = u - (solved @ np.concatenate([lam_new, change, ones], axis=1)[:, :, None])[:, :, 0]
    finite = bool(np.isfinite(x_new.sum() + lam_new.sum() + u_new.sum()))
    return u_new, math.sqrt(np.vdot(change, change).real), finite
