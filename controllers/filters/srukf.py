"""Square-root unscented (sigma-point) Kalman filter with a downdate-free measurement update."""

import math
from typing import Any

import numpy as np
from scipy.linalg.lapack import dtrtrs

from controllers.filters import kernels
from controllers.filters.base import Model, SigmaPointFilterBase, _weighted_sum, nearest_psd
from controllers.filters.sigma_points import (
    psd_factor,
    sigma_offsets_and_points,
    sigma_points,
    tria_rows,
)

__all__ = ["SquareRootUKF"]


class SquareRootUKF(SigmaPointFilterBase):
    """Square-root sigma-point filter (Brunke and Campbell; van der Merwe and Wan).

    The filter carries a lower-triangular factor ``S`` of the covariance (P = S Sᵀ) and never
    factorises P. With ``tria(A)`` the lower-triangular square root of A Aᵀ (one QR):

    - predict: sigma points ``x ± γ S[:, i]`` go through ``fx`` in one batched call;
      ``S⁻ = tria([√Wc ΔX, S_Q])``.
    - update: the sigma points are redrawn from (x⁻, S⁻) and go through ``hx`` in one call;
      ``S_zz = tria([√Wc ΔY, S_R])``, ``K = P_xz S_zz⁻ᵀ S_zz⁻¹`` by two triangular solves, and
      with ``E = ΔX − K ΔY`` the posterior factor is ``S = tria([√Wc E, K S_R])``. This is the
      Joseph form in square-root form: no Cholesky downdate, positive semidefinite for any gain,
      exact for the optimal one.

    When the centre covariance weight W0c is non-negative (alpha >= 0.5176 at beta = 2,
    kappa = 0; the default alpha = 1 gives W0c = 2) its column enters the QR like the others.
    A negative W0c needs a rank-1 Cholesky downdate; if that downdate fails the covariance is
    repaired (eigenvalues clipped) and ``stats.covariance_repairs`` counts it.

    Errors and fallbacks: as :class:`~controllers.filters.base.KalmanFilterBase`. In particular
    a factor S whose square S Sᵀ would overflow (an unstable model run long enough) raises
    :class:`~controllers.filters.base.FilterDivergence`, where the covariance-form UKF meets an
    infinite P.

    Parameters
    ----------
    fx, hx, Q, R, x0, P0
        Model and noise, see :class:`~controllers.filters.base.KalmanFilterBase`.
    alpha, beta, kappa : float
        Scaled-unscented-transform parameters. alpha = 1e-3, often quoted, makes the filter
        numerically an EKF and costs digits; keep the default unless you know why.
    **kwargs
        ``residual_x``, ``residual_z``, ``x_mean_fn``, ``z_mean_fn``, ``missing``, ``forgetting``.

    Attributes
    ----------
    x : ndarray, shape (n,)
    S : ndarray, shape (n, n)
        Lower-triangular factor of the covariance, non-negative diagonal.
    P : ndarray, shape (n, n)
        ``S @ S.T`` (computed on access; setting it refactorises).
    innovation, innovation_cov, nis
        Of the last update.
    stats : FilterStats

    Examples
    --------
    >>> import numpy as np
    >>> fx = lambda X, u: X @ np.array([[1.0, 0.0], [0.1, 1.0]])
    >>> hx = lambda X: np.sin(X[..., :1])
    >>> f = SquareRootUKF(fx, hx, 1e-4 * np.eye(2), [[1e-2]], np.zeros(2), np.eye(2))
    >>> f.predict(); f.update(np.array([0.3]))
    >>> f.stats.fallbacks
    0
    """

    def __init__(
        self,
        fx: Model,
        hx: Model,
        Q: np.ndarray,
        R: np.ndarray,
        x0: np.ndarray,
        P0: np.ndarray,
        *,
        alpha: float = 1.0,
        beta: float = 2.0,
        kappa: float = 0.0,
        **kwargs: Any,
    ):
        super().__init__(fx, hx, Q, R, x0, P0, alpha=alpha, beta=beta, kappa=kappa, **kwargs)
        self._sqrt_wc = np.sqrt(np.abs(self.weights.cov))
        self._downdate_centre = self.weights.cov[0] < 0.0

    @property
    def S(self) -> np.ndarray:
        """Lower-triangular factor of P (P = S Sᵀ)."""
        return self._S

    def _covariance(self) -> np.ndarray:
        return self._S @ self._S.T

    def _covariance_is_finite(self) -> bool:
        # trace(P) = |S|_F^2 bounds every entry of P = S Sᵀ (|P_ij| <= sqrt(P_ii P_jj)): it is
        # finite exactly when P could be formed without overflow (to a factor n), the point
        # where the covariance-form filters meet an infinite P. NaN propagates too.
        return math.isfinite(np.vdot(self._S, self._S))

    @property
    def innovation_cov(self) -> np.ndarray:
        """Covariance of the last innovation (from its factor)."""
        return self._innovation_factor @ self._innovation_factor.T

    def _skip_update(self) -> None:
        super()._skip_update()
        self._innovation_factor = np.empty((0, 0))

    def _set_covariance(self, P: np.ndarray, factor: np.ndarray) -> None:
        # C order, as the kernels return it: one compiled specialisation instead of two.
        self._S = np.ascontiguousarray(factor)

    def _factor(self, deviations: np.ndarray, noise_rows: np.ndarray) -> np.ndarray:
        """tria of the weighted deviations (rows are points) and the noise factor rows."""
        first = 1 if self._downdate_centre else 0
        if deviations.dtype == np.float64 and noise_rows.dtype == np.float64:
            factor = kernels.weighted_tria(self._sqrt_wc, deviations, first, noise_rows)
        else:
            k = deviations.shape[0]
            rows = np.empty((k - first + noise_rows.shape[0], deviations.shape[1]), order="F")
            np.multiply(self._sqrt_wc[first:, None], deviations[first:], out=rows[: k - first])
            rows[k - first :] = noise_rows
            factor = tria_rows(rows)
        if first:
            factor = self._downdate(factor, self._sqrt_wc[0] * deviations[0])
        return factor

    def _downdate(self, factor: np.ndarray, v: np.ndarray) -> np.ndarray:
        ok, downdated = kernels.cholesky_downdate(factor, v)
        if not ok:
            self.stats.covariance_repairs += 1
            return psd_factor(nearest_psd(factor @ factor.T - np.outer(v, v)), "P")
        return downdated

    def _fused(self, mean_fn, residual) -> bool:
        """Whether a step can run as one compiled call after the model's: the default mean and
        residual, and no downdate (non-negative centre weight)."""
        return mean_fn is _weighted_sum and residual is np.subtract and not self._downdate_centre

    def _predict(self, u: Any) -> None:
        w = self.weights
        propagated = self._propagate(sigma_points(self._x, self._S, w.gamma), u)
        if self._fused(self.x_mean_fn, self.residual_x):
            self._x, self._S = kernels.mean_and_tria(
                propagated, w.mean, self._sqrt_wc, self._sqrt_Q.T
            )
            return
        self._x = self.x_mean_fn(propagated, w.mean)
        self._S = self._factor(self.residual_x(propagated, self._x), self._sqrt_Q.T)

    def _update(self, z: np.ndarray, rows: np.ndarray | None) -> None:
        w = self.weights
        # Redrawn points: their offsets from x⁻ are the deviations, exactly.
        dX, points = sigma_offsets_and_points(self._x, self._S, w.gamma)
        Y = self._measure(points, rows)
        if rows is None and self._fused(self.z_mean_fn, self.residual_z):
            ok, x, S, S_zz, innovation, nis = kernels.update_tail(
                self._x, dX, Y, z, w.mean, w.cov, self._sqrt_wc, self._sqrt_R.T
            )
            if ok:  # else the path below, which takes (and counts) the pseudo-inverse
                self._x, self._S, self.innovation, self.nis = x, S, innovation, float(nis)
                self._innovation_factor = S_zz
                return
        z_pred = self.z_mean_fn(Y, w.mean)
        dY = self.residual_z(Y, z_pred)
        sqrt_R = self._sqrt_R if rows is None else self._sqrt_R[rows]
        S_zz = self._factor(dY, sqrt_R.T)
        P_xz = kernels.cross_covariance(w.cov, dX, dY)
        gain_t = self._gain_transposed(S_zz, P_xz)
        innovation = self.residual_z(z, z_pred)
        self._x = self._x + innovation @ gain_t
        self._S = self._factor(dX - dY @ gain_t, sqrt_R.T @ gain_t)
        self.innovation = innovation
        self._innovation_factor = S_zz
        whitened, info = dtrtrs(S_zz, innovation, lower=1)
        self.nis = float(whitened @ whitened) if info == 0 else np.nan

    def _gain_transposed(self, S_zz: np.ndarray, P_xz: np.ndarray) -> np.ndarray:
        """Kᵀ = P_zz⁻¹ P_xzᵀ from the factor of P_zz, pseudo-inverse if it is singular."""
        ok, gain_t = kernels.gain_transposed(S_zz, P_xz)
        if ok:
            return gain_t
        self.stats.singular_innovation += 1
        return np.linalg.pinv(S_zz @ S_zz.T, hermitian=True) @ P_xz.T

    def _inflate(self, indices: np.ndarray, extra: float) -> None:
        n = self.dim_x
        rows = np.zeros((2 * n, n), order="F")
        rows[:n] = self._S.T
        rows[n:, indices] = np.sqrt(extra) * self._S[indices].T
        self._S = tria_rows(rows)


def _cholesky_downdate(L: np.ndarray, v: np.ndarray) -> np.ndarray | None:
    """Lower-triangular factor of L Lᵀ − v vᵀ, or None when it is not positive definite."""
    L = L.copy()
    v = v.copy()
    for k in range(L.shape[0]):
        r2 = L[k, k] ** 2 - v[k] ** 2
        if not r2 > 0.0:
            return None
        r = np.sqrt(r2)
        c = r / L[k, k]
        s = v[k] / L[k, k]
        L[k, k] = r
        L[k + 1 :, k] = (L[k + 1 :, k] - s * v[k + 1 :]) / c
        v[k + 1 :] = c * v[k + 1 :] - s * L[k + 1 :, k]
    return L
