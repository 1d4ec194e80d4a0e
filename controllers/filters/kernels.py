"""Compiled (numba) linear algebra of the square-root sigma-point filter.

Scalar rewrites of the numpy / LAPACK reference code, for the sizes of a filter (n ~ 10-30), where
the reference's cost is the per-call overhead of numpy and of scipy's LAPACK wrappers:

- :func:`tria_rows`, :func:`weighted_tria`: the triangular square root by Householder QR
  (reference: :func:`controllers.filters.sigma_points._tria_rows_lapack`, LAPACK's dgeqrf);
- :func:`sigma_offsets`, :func:`sigma_points`: the sigma points' offsets, and the points
  (reference: :func:`controllers.filters.sigma_points._sigma_offsets_numpy` and ``x +`` it);
- :func:`cholesky_downdate`: the rank-1 downdate of a Cholesky factor (reference:
  ``controllers.filters.srukf._cholesky_downdate``);
- :func:`cross_covariance` and :func:`gain_transposed`: P_xz and Kᵀ = P_zz⁻¹ P_xzᵀ from the
  factor of P_zz by two triangular solves (reference: ``SquareRootUKF._gain_transposed``,
  LAPACK's dpotrs);
- :func:`mean_and_tria` and :func:`update_tail`: the SR-UKF's time update after ``fx`` and its
  measurement update after ``hx`` in one call each, for the default (weighted-sum) means and
  (subtracting) residuals (reference: ``SquareRootUKF._predict`` and ``_update`` through the
  functions above and numpy).

A QR is unique up to the signs of R's rows for a full-rank input; both the kernel and the
reference fix them so that the diagonal of L = Rᵀ is non-negative, so they agree to rounding.
"""

import math

import numpy as np
from numba import njit

__all__ = [
    "cholesky_downdate",
    "cross_covariance",
    "gain_transposed",
    "mean_and_tria",
    "sigma_offsets",
    "sigma_points",
    "tria_rows",
    "update_tail",
    "weighted_tria",
]

_JIT = {"cache": True, "error_model": "numpy"}  # IEEE results (inf, nan), no Python exceptions
_EPS = np.finfo(np.float64).eps


@njit(**_JIT)
def _triangularise(work, n):
    """Lower-triangular L (n, n), non-negative diagonal, with L Lᵀ = work workᵀ.

    ``work`` (n, k), k >= n: the rows' transpose (column j of the rows is row j here, so the
    Householder reflections run along contiguous memory); it is overwritten.
    """
    k = work.shape[1]
    for j in range(n):
        norm2 = 0.0
        for p in range(j, k):
            norm2 += work[j, p] * work[j, p]
        norm = math.sqrt(norm2)
        x0 = work[j, j]
        if norm == 0.0:
            continue
        alpha = -norm if x0 >= 0.0 else norm  # reflect away from x0: no cancellation
        v0 = x0 - alpha
        # v = (v0, work[j, j+1:]); H = I - 2 v vᵀ / vᵀv with vᵀv = -2 alpha v0.
        vv = -2.0 * alpha * v0
        work[j, j] = alpha
        for i in range(j + 1, n):
            dot = v0 * work[i, j]
            for p in range(j + 1, k):
                dot += work[j, p] * work[i, p]
            scale = 2.0 * dot / vv
            work[i, j] -= scale * v0
            for p in range(j + 1, k):
                work[i, p] -= scale * work[j, p]
    factor = np.zeros((n, n))
    for j in range(n):
        sign = math.copysign(1.0, work[j, j])
        for i in range(j, n):
            factor[i, j] = sign * work[i, j]  # L = Rᵀ, R[j, i] = work[i, j] for i >= j
    return factor


@njit(**_JIT)
def tria_rows(rows):
    """Lower-triangular L, non-negative diagonal, with L Lᵀ = rowsᵀ rows (rows: (k, n), any k).

    ``rows`` is not modified.
    """
    k, n = rows.shape
    work = np.zeros((n, max(k, n)))
    for p in range(k):
        for j in range(n):
            work[j, p] = rows[p, j]
    return _triangularise(work, n)


@njit(**_JIT)
def weighted_tria(sqrt_weights, deviations, first, noise_rows):
    """tria of the rows [sqrt_weights[i] deviations[i] for i >= first; noise_rows].

    Parameters
    ----------
    sqrt_weights : ndarray (K,)
        Square roots of the magnitudes of the covariance weights.
    deviations : ndarray (K, n)
        Sigma points' deviations from their mean, one per row.
    first : int
        First point taken (1 leaves the centre point out, for a downdate).
    noise_rows : ndarray (M, n)
        The noise factor's transpose.
    """
    k, n = deviations.shape
    m = noise_rows.shape[0]
    width = max(k - first + m, n)
    work = np.zeros((n, width))
    for p in range(first, k):
        w = sqrt_weights[p]
        for j in range(n):
            work[j, p - first] = w * deviations[p, j]
    for p in range(m):
        for j in range(n):
            work[j, k - first + p] = noise_rows[p, j]
    return _triangularise(work, n)


@njit(**_JIT)
def sigma_offsets(factor, gamma):
    """Offsets of the 2n+1 sigma points as rows: 0, γ S[:, i], −γ S[:, i]."""
    n = factor.shape[0]
    offsets = np.empty((2 * n + 1, n))
    offsets[0] = 0.0
    for i in range(n):
        for j in range(n):
            value = gamma * factor[j, i]
            offsets[1 + i, j] = value
            offsets[1 + n + i, j] = -value
    return offsets


@njit(**_JIT)
def sigma_points(x, factor, gamma):
    """(offsets, points): :func:`sigma_offsets` and ``x + offsets`` in one call (the same
    single additions, so the same bits as numpy's)."""
    offsets = sigma_offsets(factor, gamma)
    points = np.empty_like(offsets)
    for i in range(offsets.shape[0]):
        for j in range(offsets.shape[1]):
            points[i, j] = x[j] + offsets[i, j]
    return offsets, points


@njit(**_JIT)
def cholesky_downdate(factor, v):
    """(ok, L'): the lower-triangular factor of L Lᵀ − v vᵀ; ok is False (and L' undefined)
    when that is not positive definite."""
    n = factor.shape[0]
    out = factor.copy()
    v = v.copy()
    for k in range(n):
        r2 = out[k, k] * out[k, k] - v[k] * v[k]
        if not r2 > 0.0:
            return False, out
        r = math.sqrt(r2)
        c = r / out[k, k]
        s = v[k] / out[k, k]
        out[k, k] = r
        for i in range(k + 1, n):
            out[i, k] = (out[i, k] - s * v[i]) / c
            v[i] = c * v[i] - s * out[i, k]
    return True, out


@njit(**_JIT)
def cross_covariance(weights, dx, dy):
    """P_xz = Σ_i weights[i] dx[i]ᵀ dy[i]: (n, p) from deviations (K, n), (K, p)."""
    k, n = dx.shape
    p = dy.shape[1]
    out = np.zeros((n, p))
    for i in range(k):
        w = weights[i]
        for a in range(n):
            scaled = w * dx[i, a]
            for b in range(p):
                out[a, b] += scaled * dy[i, b]
    return out


@njit(**_JIT)
def gain_transposed(factor, p_xz):
    """(ok, Kᵀ): Kᵀ = (S Sᵀ)⁻¹ P_xzᵀ (p, n) from the lower-triangular factor S (p, p).

    ok is False when S is singular to working precision (its smallest diagonal entry at most
    p eps times its largest): the caller then takes a pseudo-inverse.
    """
    p = factor.shape[0]
    n = p_xz.shape[0]
    smallest, largest = np.inf, 0.0
    for i in range(p):
        d = factor[i, i]
        if d != d:  # a NaN fails the test, as numpy's min propagates it
            return False, np.empty((p, n))
        smallest = min(smallest, d)
        largest = max(largest, d)
    gain_t = np.empty((p, n))
    if not smallest > p * _EPS * largest:
        return False, gain_t
    for c in range(n):
        for i in range(p):  # S y = b
            s = p_xz[c, i]
            for q in range(i):
                s -= factor[i, q] * gain_t[q, c]
            gain_t[i, c] = s / factor[i, i]
        for i in range(p - 1, -1, -1):  # Sᵀ z = y
            s = gain_t[i, c]
            for q in range(i + 1, p):
                s -= factor[q, i] * gain_t[q, c]
            gain_t[i, c] = s / factor[i, i]
    return True, gain_t


# -- fused steps of the square-root filter with the default mean and residual -----------------


@njit(**_JIT)
def _weighted_mean(weights, points):
    k, n = points.shape
    mean = np.zeros(n)
    for i in range(k):
        w = weights[i]
        for j in range(n):
            mean[j] += w * points[i, j]
    return mean


@njit(**_JIT)
def mean_and_tria(points, mean_weights, sqrt_weights, noise_rows):
    """(mean, tria): the weighted mean of the points (rows) and the triangular factor of their
    weighted deviations with the noise rows, the time update of
    :class:`~controllers.filters.srukf.SquareRootUKF` in one call (reference: ``weights @
    points``, ``points - mean`` and :func:`weighted_tria` with ``first = 0``)."""
    mean = _weighted_mean(mean_weights, points)
    k, n = points.shape
    deviations = np.empty((k, n))
    for i in range(k):
        for j in range(n):
            deviations[i, j] = points[i, j] - mean[j]
    return mean, weighted_tria(sqrt_weights, deviations, 0, noise_rows)


@njit(**_JIT)
def update_tail(x, offsets, y, z, mean_weights, cov_weights, sqrt_weights, sqrt_r_t):
    """The measurement update of the SR-UKF after ``hx``, in one call.

    Parameters
    ----------
    x : ndarray (n,)
        Prior estimate.
    offsets : ndarray (K, n)
        The sigma points' offsets from x (their deviations, exactly).
    y : ndarray (K, p)
        hx at the sigma points.
    z : ndarray (p,)
        The measurement.
    mean_weights, cov_weights, sqrt_weights : ndarray (K,)
        Weights of the mean, of the covariance, and the square roots of the latter's
        magnitudes (all non-negative here: no downdate).
    sqrt_r_t : ndarray (p, p)
        The transpose of the measurement noise's factor.

    Returns
    -------
    (ok, x, S, S_zz, innovation, nis)
        ``ok`` False when the innovation factor is singular (the caller takes the
        pseudo-inverse path; the rest is then undefined). Reference: ``SquareRootUKF._update``.
    """
    k, n = offsets.shape
    p = y.shape[1]
    z_pred = _weighted_mean(mean_weights, y)
    dy = np.empty((k, p))
    for i in range(k):
        for j in range(p):
            dy[i, j] = y[i, j] - z_pred[j]
    s_zz = weighted_tria(sqrt_weights, dy, 0, sqrt_r_t)
    ok, gain_t = gain_transposed(s_zz, cross_covariance(cov_weights, offsets, dy))
    innovation = np.empty(p)
    for j in range(p):
        innovation[j] = z[j] - z_pred[j]
    if not ok:
        return False, x, s_zz, s_zz, innovation, np.nan
    x_new = x.copy()
    for j in range(p):
        for a in range(n):
            x_new[a] += innovation[j] * gain_t[j, a]
    residual = offsets.copy()  # E = dX - dY Kᵀ
    for i in range(k):
        for j in range(p):
            d = dy[i, j]
            for a in range(n):
                residual[i, a] -= d * gain_t[j, a]
    noise = np.zeros((p, n))  # S_Rᵀ Kᵀ
    for i in range(p):
        for j in range(p):
            s = sqrt_r_t[i, j]
            for a in range(n):
                noise[i, a] += s * gain_t[j, a]
    factor = weighted_tria(sqrt_weights, residual, 0, noise)
    nis = 0.0  # |S_zz⁻¹ innovation|², S_zz regular here
    whitened = np.empty(p)
    for i in range(p):
        s = innovation[i]
        for q in range(i):
            s -= s_zz[i, q] * whitened[q]
        whitened[i] = s / s_zz[i, i]
        nis += whitened[i] * whitened[i]
    return True, x_new, factor, s_zz, innovation, nis
