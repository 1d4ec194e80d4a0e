"""Extended Kalman filter with analytic or batched numerical Jacobians and a Joseph-form update."""

from collections.abc import Callable
from typing import Any

import numpy as np

from controllers.filters.base import (
    CovarianceFormMixin,
    FilterDivergence,
    KalmanFilterBase,
    Model,
    _all_finite,
    symmetric,
)
from controllers.numdiff import jacobian

__all__ = ["ExtendedKalmanFilter"]

_JACOBIAN_METHODS = ("auto", "complex", "central")


class ExtendedKalmanFilter(CovarianceFormMixin, KalmanFilterBase):
    """Extended Kalman filter with the interface of the sigma-point filters.

    Predict: x⁻ = f(x, u), P⁻ = F P Fᵀ + Q. Update: K = P Hᵀ P_zz⁻¹ by Cholesky and the Joseph
    form P = (I − KH) P⁻ (I − KH)ᵀ + K R Kᵀ, which stays positive semidefinite for any gain.

    Parameters
    ----------
    fx, hx, Q, R, x0, P0
        Model and noise, see :class:`~controllers.filters.base.KalmanFilterBase`; ``fx`` and
        ``hx`` are called with a batch of one point, shape (1, n).
    jacobians : (F, H), optional
        Analytic Jacobians ``F(x, u) -> (n, n)`` and ``H(x) -> (m, n)`` at a single point x of
        shape (n,). Without them both come from :func:`controllers.numdiff.jacobian` (all n
        perturbed points in one batched model call).
    jacobian_method : {"auto", "complex", "central"}
        Method of the numerical Jacobians. "auto" tries the complex step once and keeps central
        differences for the rest of the run if the model rejects complex input.
    **kwargs
        ``residual_z``, ``missing``, ``forgetting``.

    Errors and fallbacks
    --------------------
    As :class:`~controllers.filters.base.KalmanFilterBase`, and: a Jacobian (analytic or
    numerical) with NaN or inf entries raises
    :class:`~controllers.filters.base.FilterDivergence` naming it (it would otherwise turn x
    and P into NaN); the numerical Jacobians call ``fx`` / ``hx`` with all perturbed points in
    one batch, and a model that does not return one row per point raises a ValueError with the
    shapes expected and returned.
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
        jacobians: tuple[Callable, Callable] | None = None,
        jacobian_method: str = "auto",
        **kwargs: Any,
    ):
        if jacobians is not None and (
            not isinstance(jacobians, tuple | list)
            or len(jacobians) != 2
            or not all(callable(j) for j in jacobians)
        ):
            raise ValueError(
                f"jacobians must be a pair of callables (F(x, u), H(x)), got {jacobians!r}"
            )
        if not (isinstance(jacobian_method, str) and jacobian_method in _JACOBIAN_METHODS):
            raise ValueError(
                f"jacobian_method must be one of {_JACOBIAN_METHODS}, got {jacobian_method!r}"
            )
        super().__init__(fx, hx, Q, R, x0, P0, **kwargs)
        self.jacobians = jacobians
        self._methods = {"fx": jacobian_method, "hx": jacobian_method}

    def _numerical_jacobian(self, name: str, model: Callable, x: np.ndarray) -> np.ndarray:
        method = self._methods[name]
        width = self.dim_x if name == "fx" else self.dim_z

        def fun(points):
            values = model(points)
            if np.shape(values) != (points.shape[0], width):
                raise ValueError(
                    f"{name} must map shape {points.shape} to {(points.shape[0], width)} (the "
                    f"numerical Jacobian passes all perturbed points in one batch), returned "
                    f"{np.shape(values)}"
                )
            return values

        if method == "auto":
            try:
                result = jacobian(fun, x[None], method="complex")[0]
                self._methods[name] = "complex"
                return result
            except (TypeError, ValueError, np.exceptions.ComplexWarning):
                self._methods[name] = method = "central"
        return jacobian(fun, x[None], method=method)[0]

    def _jacobian_f(self, x: np.ndarray, u: Any) -> np.ndarray:
        if self.jacobians is None:
            F = self._numerical_jacobian("fx", lambda X: self.fx(X, u), x)
        else:
            F = np.asarray(self.jacobians[0](x, u), dtype=float)
        if F.shape != (self.dim_x, self.dim_x):
            raise ValueError(
                f"the Jacobian of fx must have shape {(self.dim_x,) * 2}, got {F.shape}"
            )
        if not _all_finite(F):
            raise FilterDivergence(f"the Jacobian of fx has NaN or inf entries at x = {x}")
        return F

    def _jacobian_h(self, x: np.ndarray) -> np.ndarray:
        if self.jacobians is None:
            H = self._numerical_jacobian("hx", self.hx, x)
        else:
            H = np.asarray(self.jacobians[1](x), dtype=float)
        if H.shape != (self.dim_z, self.dim_x):
            raise ValueError(
                f"the Jacobian of hx must have shape {(self.dim_z, self.dim_x)}, got {H.shape}"
            )
        if not _all_finite(H):
            raise FilterDivergence(f"the Jacobian of hx has NaN or inf entries at x = {x}")
        return H

    def _predict(self, u: Any) -> None:
        x_next = self._propagate(self._x[None], u)[0]
        F = self._jacobian_f(self._x, u)
        self._x = x_next
        self._P = symmetric(F @ self._P @ F.T + self._Q)

    def _update(self, z: np.ndarray, rows: np.ndarray | None) -> None:
        H = self._jacobian_h(self._x)
        z_pred = self._measure(self._x[None], rows)[0]
        if rows is not None:
            H = H[rows]
        R = self._R if rows is None else self._R[np.ix_(rows, rows)]
        PHt = self._P @ H.T
        P_zz = symmetric(H @ PHt + R)
        innovation = self.residual_z(z, z_pred)
        gain_t, self.nis = self._gain_and_nis(P_zz, PHt, innovation)
        self._x = self._x + innovation @ gain_t
        A = np.eye(self.dim_x) - gain_t.T @ H
        self._P = symmetric(A @ self._P @ A.T + gain_t.T @ R @ gain_t)
        self.innovation = innovation
        self._innovation_cov = P_zz
