"""The interface the SR-UKF, UKF and EKF share: model convention, noise matrices, measurements.

Model convention: ``fx(X, u)`` and ``hx(X)`` map a batch of points, an array of shape (k, n)
whose rows are points, to (k, n) and (k, m). The filters call them once per step with every
sigma point (or, for the EKF, with the points of a batched numerical Jacobian).
"""

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from scipy.linalg.lapack import dpotrf, dpotrs

from controllers.filters.sigma_points import psd_factor, scaled_weights

__all__ = [
    "CovarianceFormMixin",
    "FilterDivergence",
    "FilterStats",
    "KalmanFilterBase",
    "SigmaPointFilterBase",
    "nearest_psd",
    "symmetric",
]

Model = Callable[..., np.ndarray]
Residual = Callable[[np.ndarray, np.ndarray], np.ndarray]
MeanFunction = Callable[[np.ndarray, np.ndarray], np.ndarray]

_MISSING_POLICIES = ("raise", "skip")


class FilterDivergence(ValueError):
    """The filter cannot go on: its process or measurement model (or, for the EKF, a Jacobian)
    returned non-finite values at its sigma points or estimate (a state the model cannot
    represent), or its estimate or covariance overflowed (an unstable model run too long)."""


@dataclass
class FilterStats:
    """Counters of a filter run; every numerical fallback is counted, none is silent.

    Attributes
    ----------
    predicts, updates : int
        Completed time and measurement updates.
    skipped_rows : int
        Measurement entries that were NaN and skipped (``missing="skip"``).
    covariance_repairs : int
        Times a covariance (or its factor) was not positive definite and was replaced by the
        nearest positive semidefinite matrix (eigenvalues clipped). The plain UKF needs this when
        its Cholesky of P fails; the square-root filter only on a failed rank-1 downdate, which
        needs a negative centre weight (alpha < 0.5176 at beta = 2, kappa = 0).
    singular_innovation : int
        Times the innovation covariance was singular and the gain used a pseudo-inverse.
    restarts : int
        Times a filter in the loop diverged and was replaced by a fresh one that carries these
        counters on (:func:`controllers.in_the_loop.advance_filter`).
    """

    predicts: int = 0
    updates: int = 0
    skipped_rows: int = 0
    covariance_repairs: int = 0
    singular_innovation: int = 0
    restarts: int = 0

    @property
    def fallbacks(self) -> int:
        """Total number of numerical fallbacks."""
        return self.covariance_repairs + self.singular_innovation + self.restarts

    def as_dict(self) -> dict[str, int]:
        counts = {f.name: getattr(self, f.name) for f in fields(self)}
        counts["fallbacks"] = self.fallbacks
        return counts

    def __add__(self, other: "FilterStats") -> "FilterStats":
        return FilterStats(
            **{f.name: getattr(self, f.name) + getattr(other, f.name) for f in fields(self)}
        )


def _float_array(value: Any, name: str) -> np.ndarray:
    """``np.array(value, dtype=float)``, with a TypeError naming ``name`` if it is not numeric."""
    if isinstance(value, str | bytes):
        raise TypeError(f"{name} must be numeric, got {type(value).__name__} {value!r}")
    try:
        return np.array(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise TypeError(f"{name} must be a numeric array, got {value!r} ({error})") from None


def _vector(value: Any, name: str, size: int | None = None) -> np.ndarray:
    array = _float_array(value, name)
    if array.ndim != 1 or (size is not None and array.size != size):
        expected = "(n,)" if size is None else f"({size},)"
        raise ValueError(f"{name} must have shape {expected}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite")
    return array


def _all_finite(array: np.ndarray) -> bool:
    """Whether every entry is finite: a sum is non-finite when an entry is (NaN and inf
    propagate) and costs a fraction of an elementwise test, which only runs to tell an
    overflowing sum of finite entries from a non-finite entry."""
    return math.isfinite(array.sum()) or bool(np.isfinite(array).all())


def nearest_psd(P: np.ndarray) -> np.ndarray:
    """The symmetric matrix with P's eigenvectors and its eigenvalues clipped at zero."""
    eigvals, eigvecs = np.linalg.eigh(0.5 * (P + P.T))
    return (eigvecs * np.clip(eigvals, 0.0, None)) @ eigvecs.T


class KalmanFilterBase(ABC):
    """Shared state, noise matrices and measurement handling of the three filters.

    Parameters
    ----------
    fx : callable
        ``fx(X, u) -> X_next``, batched over rows: (k, n) -> (k, n).
    hx : callable
        ``hx(X) -> Z``, batched over rows: (k, n) -> (k, m).
    Q : array_like, shape (n, n)
        Process noise covariance (symmetric positive semidefinite).
    R : array_like, shape (m, m)
        Measurement noise covariance (symmetric positive semidefinite).
    x0 : array_like, shape (n,)
        Initial state estimate.
    P0 : array_like, shape (n, n)
        Initial covariance (symmetric positive semidefinite).
    residual_z : callable, optional
        ``residual_z(a, b)``, the difference of measurements, broadcasting like ``np.subtract``
        (the default); wrap angles here.
    missing : {"raise", "skip"}
        What to do with NaN entries of a measurement: raise a ValueError, or treat them as
        missing and update with the remaining rows only.
    forgetting : (indices, lam), optional
        Before every prediction divide the marginal covariance of the states ``indices`` by
        ``lam`` (0 < lam <= 1), keeping their cross-covariances: recursive-least-squares
        forgetting, used for parameters appended to the state.

    Errors and fallbacks
    --------------------
    Invalid arguments raise at construction (TypeError for a non-numeric array, ValueError for
    a non-callable model, a wrong shape or a matrix that is not symmetric positive
    semidefinite; the message names the argument). Model outputs are checked at every call:
    a wrong shape (e.g. a model that is not batched over rows) raises ValueError with the
    shapes expected and returned.
    A run that cannot go on raises :class:`FilterDivergence`: non-finite model (or Jacobian)
    values, or an estimate or covariance that is no longer finite (or, in square-root form,
    whose square would overflow) after a predict or an update. Numerical repairs that let the
    run go on are counted in :attr:`stats` (:class:`FilterStats`), never silent.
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
        residual_z: Residual | None = None,
        missing: str = "raise",
        forgetting: tuple[Sequence[int], float] | None = None,
    ):
        for name, model in (("fx", fx), ("hx", hx)):
            if not callable(model):
                raise ValueError(f"{name} must be callable, got {type(model).__name__}")
        if residual_z is not None and not callable(residual_z):
            raise ValueError(
                f"residual_z must be callable or None, got {type(residual_z).__name__}"
            )
        if not (isinstance(missing, str) and missing in _MISSING_POLICIES):
            raise ValueError(f"missing must be one of {_MISSING_POLICIES}, got {missing!r}")
        self.fx = fx
        self.hx = hx
        self.residual_z = np.subtract if residual_z is None else residual_z
        self.missing = missing
        self._x = _vector(x0, "x0")
        if self._x.size == 0:
            raise ValueError("x0 must have at least one entry")
        self.dim_x = self._x.size
        self.Q = Q
        R = _float_array(R, "R")
        if R.ndim != 2:
            raise ValueError(f"R must be a square matrix, got shape {R.shape}")
        self.dim_z = R.shape[0]
        self.R = R
        self._set_covariance(*self._checked(P0, "P0", self.dim_x))
        self._forgetting = self._check_forgetting(forgetting)
        self.stats = FilterStats()
        self._skip_update()

    @property
    def innovation_cov(self) -> np.ndarray:
        """Covariance of the last innovation ``innovation`` (empty before the first update)."""
        return self._innovation_cov

    # -- state and noise ------------------------------------------------------------------------
    @property
    def x(self) -> np.ndarray:
        """State estimate, shape (n,)."""
        return self._x

    @x.setter
    def x(self, value: np.ndarray) -> None:
        self._x = _vector(value, "x", self.dim_x)

    @property
    def P(self) -> np.ndarray:
        """Covariance of the estimate, shape (n, n)."""
        return self._covariance()

    @P.setter
    def P(self, value: np.ndarray) -> None:
        self._set_covariance(*self._checked(value, "P", self.dim_x))

    @property
    def Q(self) -> np.ndarray:
        """Process noise covariance, shape (n, n)."""
        return self._Q

    @Q.setter
    def Q(self, value: np.ndarray) -> None:
        self._Q, self._sqrt_Q = self._checked(value, "Q", self.dim_x)

    @property
    def R(self) -> np.ndarray:
        """Measurement noise covariance, shape (m, m)."""
        return self._R

    @R.setter
    def R(self, value: np.ndarray) -> None:
        self._R, self._sqrt_R = self._checked(value, "R", self.dim_z)

    @staticmethod
    def _checked(value: np.ndarray, name: str, size: int) -> tuple[np.ndarray, np.ndarray]:
        """A validated symmetric PSD matrix and its lower-triangular factor."""
        value = _float_array(value, name)
        if value.shape != (size, size):
            raise ValueError(f"{name} must have shape ({size}, {size}), got {value.shape}")
        factor = psd_factor(value, name)
        return 0.5 * (value + value.T), factor

    @abstractmethod
    def _set_covariance(self, P: np.ndarray, factor: np.ndarray) -> None: ...

    @abstractmethod
    def _covariance(self) -> np.ndarray: ...

    def _check_forgetting(self, forgetting):
        if forgetting is None:
            return None
        try:
            indices, lam = forgetting
            indices = np.asarray(indices).ravel()
            lam = float(lam)
        except (TypeError, ValueError):
            raise TypeError(
                f"forgetting must be a pair (indices, lam) or None, got {forgetting!r}"
            ) from None
        if indices.dtype.kind not in "iu" and indices.size:
            raise TypeError(f"forgetting indices must be integers, got {indices}")
        indices = indices.astype(int)
        if indices.size == 0 or indices.min() < 0 or indices.max() >= self.dim_x:
            raise ValueError(f"forgetting indices must lie in [0, {self.dim_x}), got {indices}")
        if not 0.0 < lam <= 1.0:
            raise ValueError(f"forgetting factor must lie in (0, 1], got {lam!r}")
        return indices, 1.0 / lam - 1.0

    # -- model calls ----------------------------------------------------------------------------
    def _propagate(self, X: np.ndarray, u) -> np.ndarray:
        out = np.asarray(self.fx(X, u), dtype=float)
        if out.shape != X.shape:
            raise ValueError(f"fx must map shape {X.shape} to {X.shape}, returned {out.shape}")
        if not _all_finite(out):
            raise FilterDivergence("fx returned non-finite values")
        return out

    def _measure(self, X: np.ndarray, rows: np.ndarray | None) -> np.ndarray:
        out = np.asarray(self.hx(X), dtype=float)
        if out.shape != (X.shape[0], self.dim_z):
            raise ValueError(
                f"hx must map shape {X.shape} to {(X.shape[0], self.dim_z)}, returned {out.shape}"
            )
        if not _all_finite(out):
            raise FilterDivergence("hx returned non-finite values")
        return out if rows is None else out[:, rows]

    def _measurement(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Validate z; return the rows to use and their indices (None when all rows are used)."""
        z = _float_array(z, "z")
        if z.shape != (self.dim_z,):
            raise ValueError(f"z must have shape ({self.dim_z},), got {z.shape}")
        if _all_finite(z):
            return z, None
        if np.isinf(z).any():
            raise ValueError("z must not contain infinite entries")
        missing = np.isnan(z)
        if self.missing == "raise":
            raise ValueError(
                f"z has NaN entries at rows {np.flatnonzero(missing).tolist()}; construct the "
                "filter with missing='skip' to treat them as missing measurements"
            )
        self.stats.skipped_rows += int(missing.sum())
        rows = np.flatnonzero(~missing)
        return z[rows], rows

    def _skip_update(self) -> None:
        self.innovation = np.empty(0)
        self._innovation_cov = np.empty((0, 0))
        self.nis = np.nan

    # -- public recursion -----------------------------------------------------------------------
    def predict(self, u: Any = None) -> None:
        """Time update with input ``u`` (passed to ``fx`` unchanged)."""
        if self._forgetting is not None:
            self._inflate(*self._forgetting)
        self._predict(u)
        self._check_finite("predict")
        self.stats.predicts += 1

    def update(self, z: np.ndarray) -> None:
        """Measurement update with ``z`` of shape (m,); see ``missing`` for NaN entries."""
        z, rows = self._measurement(z)
        if z.size == 0:
            self._skip_update()
            return
        self._update(z, rows)
        self._check_finite("update")
        self.stats.updates += 1

    def _check_finite(self, stage: str) -> None:
        """FilterDivergence unless the estimate and the covariance are still representable."""
        # A sum is non-finite when an entry is (NaN and inf propagate), and costs a fraction of
        # an elementwise test.
        if not (math.isfinite(self._x.sum()) and self._covariance_is_finite()):
            raise FilterDivergence(
                f"the estimate or its covariance overflowed or became NaN in {stage} "
                f"(max |x| = {np.abs(self._x).max():.3g}); the model is unstable over this run "
                "or the noise is inconsistent with it"
            )

    @abstractmethod
    def _covariance_is_finite(self) -> bool:
        """Whether the covariance (and, in square-root form, its square) is finite."""

    @abstractmethod
    def _predict(self, u: Any) -> None: ...

    @abstractmethod
    def _update(self, z: np.ndarray, rows: np.ndarray | None) -> None: ...

    @abstractmethod
    def _inflate(self, indices: np.ndarray, extra: float) -> None:
        """Add ``extra`` times the marginal covariance of ``indices`` to that block."""


class SigmaPointFilterBase(KalmanFilterBase):
    """Sigma-point weights and mean/residual functions shared by the UKF and the SR-UKF.

    Parameters
    ----------
    alpha, beta, kappa : float
        Scaled-unscented-transform parameters (see :func:`scaled_weights`).
    residual_x : callable, optional
        ``residual_x(a, b)``, the difference of states, broadcasting like ``np.subtract``.
    x_mean_fn, z_mean_fn : callable, optional
        ``mean(points, weights)`` with points of shape (k, n) and weights (k,); default the
        weighted sum ``weights @ points``. Use circular means for angles.
    **kwargs
        See :class:`KalmanFilterBase`.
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
        residual_x: Residual | None = None,
        x_mean_fn: MeanFunction | None = None,
        z_mean_fn: MeanFunction | None = None,
        **kwargs: Any,
    ):
        super().__init__(fx, hx, Q, R, x0, P0, **kwargs)
        self.weights = scaled_weights(self.dim_x, alpha, beta, kappa)
        self.residual_x = np.subtract if residual_x is None else residual_x
        self.x_mean_fn = _weighted_sum if x_mean_fn is None else x_mean_fn
        self.z_mean_fn = _weighted_sum if z_mean_fn is None else z_mean_fn


def _weighted_sum(points: np.ndarray, weights: np.ndarray) -> np.ndarray:
    return weights @ points


class CovarianceFormMixin:
    """Storage of P itself and the Cholesky-based gain, shared by the plain UKF and the EKF."""

    def _covariance(self) -> np.ndarray:
        return self._P

    def _set_covariance(self, P: np.ndarray, factor: np.ndarray) -> None:
        self._P = P

    def _inflate(self, indices: np.ndarray, extra: float) -> None:
        self._P[np.ix_(indices, indices)] *= 1.0 + extra

    def _covariance_is_finite(self) -> bool:
        return math.isfinite(self._P.sum())

    def _gain_and_nis(self, P_zz: np.ndarray, P_xz: np.ndarray, innovation: np.ndarray):
        """Kᵀ = P_zz⁻¹ P_xzᵀ and the NIS, by Cholesky; pseudo-inverse (counted) if singular."""
        factor, info = dpotrf(P_zz, lower=1, clean=1)
        if info == 0:
            gain_t = dpotrs(factor, P_xz.T, lower=1)[0]
            whitened = dpotrs(factor, innovation, lower=1)[0]
        else:
            self.stats.singular_innovation += 1
            inverse = np.linalg.pinv(P_zz, hermitian=True)
            gain_t = inverse @ P_xz.T
            whitened = inverse @ innovation
        return gain_t, float(innovation @ whitened)


def symmetric(P: np.ndarray) -> np.ndarray:
    """The symmetric part of P (rounding makes products like F P Fᵀ slightly asymmetric)."""
    return 0.5 * (P + P.T)
