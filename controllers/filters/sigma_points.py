"""Scaled sigma points and weights, and the triangular factor helpers the filters share.

The hot path calls LAPACK through ``scipy.linalg.lapack`` directly (``dgeqrf``, ``dpotrf``): the
``scipy.linalg.qr`` / ``cholesky`` wrappers cost 10-20 µs of argument checking per call, more than
the factorisation itself at the sizes of a filter (n ~ 10). Real float64 input goes further and
runs compiled kernels (:mod:`controllers.filters.kernels`: a Householder QR, numba); the LAPACK
path (``_tria_rows_lapack``) and the numpy one (``_sigma_offsets_numpy``) stay as the reference.
"""

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.linalg.lapack import dgeqrf, dpotrf

from controllers.filters import kernels

__all__ = [
    "SigmaWeights",
    "psd_factor",
    "scaled_weights",
    "sigma_offsets",
    "sigma_offsets_and_points",
    "sigma_points",
    "tria",
    "tria_rows",
]

_BLOCK = 64  # LAPACK block size bound for the QR workspace


@dataclass(frozen=True)
class SigmaWeights:
    """Weights of the scaled unscented transform (van der Merwe), for dimension ``n``.

    Attributes
    ----------
    mean, cov : ndarray, shape (2n+1,)
        Weights of the mean and of the covariance; entry 0 belongs to the centre point.
    gamma : float
        Spread of the points: sigma point ``i`` is ``x ± gamma * S[:, i]``.
    """

    mean: np.ndarray
    cov: np.ndarray
    gamma: float

    @property
    def n_points(self) -> int:
        return self.mean.size


def scaled_weights(n: int, alpha: float = 1.0, beta: float = 2.0, kappa: float = 0.0):
    """Weights of the scaled unscented transform.

    λ = α²(n + κ) − n, γ = √(n + λ), W0m = λ/(n + λ), W0c = W0m + 1 − α² + β,
    Wi = 1/(2(n + λ)). With β = 2, κ = 0 the centre covariance weight W0c is negative when
    α < 0.5176; the default α = 1 gives W0m = 0, W0c = 2 and no negative weight.

    Parameters
    ----------
    n : int
        State dimension.
    alpha, beta, kappa : float
        Spread, prior-knowledge and secondary scaling parameters (FilterPy's
        ``MerweScaledSigmaPoints`` uses the same definitions).

    Returns
    -------
    SigmaWeights
    """
    if int(n) != n or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    if not (np.isfinite(alpha) and alpha > 0):
        raise ValueError(f"alpha must be positive, got {alpha!r}")
    if not np.isfinite(beta):
        raise ValueError(f"beta must be finite, got {beta!r}")
    spread = alpha**2 * (n + kappa)  # n + λ
    if not (np.isfinite(spread) and spread > 0):
        raise ValueError(f"kappa must satisfy alpha**2 * (n + kappa) > 0, got kappa={kappa!r}")
    lam = spread - n
    mean = np.full(2 * n + 1, 0.5 / spread)
    cov = mean.copy()
    mean[0] = lam / spread
    cov[0] = mean[0] + 1.0 - alpha**2 + beta
    return SigmaWeights(mean=mean, cov=cov, gamma=float(np.sqrt(spread)))


def sigma_offsets(factor: np.ndarray, gamma: float) -> np.ndarray:
    """Offsets of the 2n+1 sigma points from the mean as rows: 0, γ S[:, i], −γ S[:, i].

    ``factor`` is any square root of the covariance (P = S Sᵀ). The order matches FilterPy's
    ``MerweScaledSigmaPoints``.
    """
    if _is_float64_matrix(factor):
        return kernels.sigma_offsets(factor, float(gamma))
    return _sigma_offsets_numpy(factor, gamma)


def _is_float64_matrix(a) -> bool:
    return isinstance(a, np.ndarray) and a.dtype == np.float64 and a.ndim == 2


def _sigma_offsets_numpy(factor: np.ndarray, gamma: float) -> np.ndarray:
    """The numpy reference of :func:`sigma_offsets`."""
    n = factor.shape[0]
    offsets = np.empty((2 * n + 1, n))
    offsets[0] = 0.0
    np.multiply(gamma, factor.T, out=offsets[1 : n + 1])
    np.negative(offsets[1 : n + 1], out=offsets[n + 1 :])
    return offsets


def sigma_points(x: np.ndarray, factor: np.ndarray, gamma: float) -> np.ndarray:
    """The 2n+1 sigma points ``x``, ``x ± γ S[:, i]`` as rows, shape (2n+1, n)."""
    return sigma_offsets_and_points(x, factor, gamma)[1]


def sigma_offsets_and_points(
    x: np.ndarray, factor: np.ndarray, gamma: float
) -> tuple[np.ndarray, np.ndarray]:
    """(:func:`sigma_offsets`, :func:`sigma_points`), in one compiled call for float64 input."""
    if _is_float64_matrix(factor) and isinstance(x, np.ndarray) and x.dtype == np.float64:
        return kernels.sigma_points(x, factor, float(gamma))
    offsets = _sigma_offsets_numpy(factor, gamma)
    return offsets, x + offsets


def tria_rows(rows: np.ndarray) -> np.ndarray:
    """Lower-triangular L, non-negative diagonal, with L Lᵀ = rowsᵀ rows (rows: shape (k, n)).

    ``rows`` may be overwritten.
    """
    if _is_float64_matrix(rows):
        return kernels.tria_rows(rows)
    return _tria_rows_lapack(rows)


def _tria_rows_lapack(rows: np.ndarray) -> np.ndarray:
    """The LAPACK reference of :func:`tria_rows` (``rows`` is overwritten when it is a
    Fortran-ordered float64 array)."""
    k, n = rows.shape
    if k < n:
        rows = np.vstack([rows, np.zeros((n - k, n))])
    # An explicit workspace saves LAPACK's size query, a third of the call at n ~ 10.
    qr, _, _, info = dgeqrf(rows, lwork=_BLOCK * n, overwrite_a=1)
    if info != 0:
        raise ValueError(f"dgeqrf failed with info={info}")
    r = qr[:n] * _upper_mask(n)
    # A QR is unique up to the signs of R's rows; fix them so that L is the Cholesky factor.
    r *= np.copysign(1.0, r.diagonal())[:, None]
    return r.T


@lru_cache(maxsize=64)
def _upper_mask(n: int) -> np.ndarray:
    mask = np.triu(np.ones((n, n)))
    mask.flags.writeable = False
    return mask


def tria(A: np.ndarray) -> np.ndarray:
    """Triangularisation: the lower-triangular S with positive diagonal and S Sᵀ = A Aᵀ.

    ``tria(A)`` is the transpose of the R factor of a QR decomposition of ``Aᵀ``, with the signs
    fixed so that the diagonal is non-negative. ``A`` has shape (n, k) with any k.
    """
    A = np.asarray(A, dtype=float)
    if A.ndim != 2:
        raise ValueError(f"A must be a 2-D array, got shape {A.shape}")
    return tria_rows(np.array(A.T, order="F"))


def psd_factor(M: np.ndarray, name: str, *, allow_singular: bool = True) -> np.ndarray:
    """Validate a symmetric positive (semi)definite matrix and return a lower-triangular factor.

    Parameters
    ----------
    M : array_like, shape (n, n)
    name : str
        Argument name used in error messages.
    allow_singular : bool
        Accept a singular PSD matrix (its factor then has zeros on the diagonal).

    Returns
    -------
    ndarray, shape (n, n)
        Lower-triangular L with L Lᵀ = M.
    """
    M = np.asarray(M, dtype=float)
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise ValueError(f"{name} must be a square matrix, got shape {M.shape}")
    if not np.all(np.isfinite(M)):
        raise ValueError(f"{name} must be finite")
    scale = np.max(np.abs(M), initial=0.0)
    if np.max(np.abs(M - M.T), initial=0.0) > 1e-12 * scale:
        raise ValueError(f"{name} must be symmetric")
    M = 0.5 * (M + M.T)
    # Cholesky keeps the relative accuracy of badly scaled matrices; eigh only handles the
    # singular case, where its absolute accuracy (eps * |M|) is the best available.
    chol, info = dpotrf(M, lower=1, clean=1)
    if info == 0:
        return chol
    if info < 0:
        raise ValueError(f"dpotrf failed with info={info}")
    eigvals, eigvecs = np.linalg.eigh(M)
    tol = M.shape[0] * np.finfo(float).eps * max(scale, np.finfo(float).tiny)
    if eigvals[0] < -tol:
        raise ValueError(
            f"{name} must be positive semidefinite (smallest eigenvalue {eigvals[0]:.3g})"
        )
    if not allow_singular and eigvals[0] <= 0.0:
        raise ValueError(f"{name} must be positive definite (smallest eigenvalue {eigvals[0]:.3g})")
    return tria(eigvecs * np.sqrt(np.clip(eigvals, 0.0, None)))
