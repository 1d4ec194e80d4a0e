"""Covariance-form unscented Kalman filter: the reference the square-root form must equal."""

from typing import Any

import numpy as np
from scipy.linalg.lapack import dpotrf

from controllers.filters.base import (
    CovarianceFormMixin,
    SigmaPointFilterBase,
    nearest_psd,
    symmetric,
)
from controllers.filters.sigma_points import sigma_offsets, sigma_points

__all__ = ["UnscentedKalmanFilter"]


class UnscentedKalmanFilter(CovarianceFormMixin, SigmaPointFilterBase):
    """Unscented Kalman filter in covariance form, FilterPy's algorithm with batched model calls.

    Same arguments as :class:`~controllers.filters.srukf.SquareRootUKF`. Each predict and each
    update draws sigma points from a Cholesky factor of P (the update redraws them from the
    predicted x⁻, P⁻, as FilterPy does); the posterior is P = P⁻ − K P_zz Kᵀ. That subtraction
    loses positive definiteness when the sensors are precise and the states badly scaled; then
    the Cholesky of the next step fails, P is repaired (eigenvalues clipped at zero, plus a
    relative jitter so that it factorises) and ``stats.covariance_repairs`` counts it.

    Attributes
    ----------
    x, P, innovation, innovation_cov, nis, stats
        As for the square-root filter.
    """

    def _cholesky(self) -> np.ndarray:
        factor, info = dpotrf(self._P, lower=1, clean=1)
        if info == 0:
            return factor
        self.stats.covariance_repairs += 1
        repaired = nearest_psd(self._P)
        jitter = self.dim_x * np.finfo(float).eps * max(np.trace(repaired), np.finfo(float).tiny)
        self._P = repaired + jitter * np.eye(self.dim_x)
        factor, info = dpotrf(self._P, lower=1, clean=1)
        if info != 0:
            raise np.linalg.LinAlgError("covariance could not be repaired")
        return factor

    def _predict(self, u: Any) -> None:
        w = self.weights
        propagated = self._propagate(sigma_points(self._x, self._cholesky(), w.gamma), u)
        self._x = self.x_mean_fn(propagated, w.mean)
        dX = self.residual_x(propagated, self._x)
        self._P = symmetric((w.cov[:, None] * dX).T @ dX + self._Q)

    def _update(self, z: np.ndarray, rows: np.ndarray | None) -> None:
        w = self.weights
        dX = sigma_offsets(self._cholesky(), w.gamma)
        Y = self._measure(self._x + dX, rows)
        z_pred = self.z_mean_fn(Y, w.mean)
        dY = self.residual_z(Y, z_pred)
        R = self._R if rows is None else self._R[np.ix_(rows, rows)]
        weighted_dY = w.cov[:, None] * dY
        P_zz = symmetric(weighted_dY.T @ dY + R)
        innovation = self.residual_z(z, z_pred)
        gain_t, self.nis = self._gain_and_nis(P_zz, dX.T @ weighted_dY, innovation)
        self._x = self._x + innovation @ gain_t
        self._P = symmetric(self._P - gain_t.T @ P_zz @ gain_t)
        self.innovation = innovation
        self._innovation_cov = P_zz
