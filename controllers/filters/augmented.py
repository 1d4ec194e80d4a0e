"""Joint state and parameter estimation: append parameters to the state of a model."""

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import block_diag

from controllers.filters.base import KalmanFilterBase

__all__ = ["AugmentedModel", "augment_with_parameters"]


@dataclass(frozen=True)
class AugmentedModel:
    """A model whose state is ``[x, θ]``: the plant state followed by its parameters.

    Attributes
    ----------
    fx, hx : callable
        ``fx(Z, u)`` and ``hx(Z)`` on augmented points Z of shape (k, n + p) (or (n + p,)).
    Q, x0, P0 : ndarray
        Augmented process noise, initial estimate and covariance (block diagonal).
    n_states, n_params : int
    forgetting : (indices, lam) or None
        Forgetting on the parameter block, ready to pass to a filter.
    """

    fx: Callable[[np.ndarray, Any], np.ndarray]
    hx: Callable[[np.ndarray], np.ndarray]
    Q: np.ndarray
    x0: np.ndarray
    P0: np.ndarray
    n_states: int
    n_params: int
    forgetting: tuple[np.ndarray, float] | None

    def states(self, Z: np.ndarray) -> np.ndarray:
        """The plant-state part of augmented vectors (last axis)."""
        return np.asarray(Z)[..., : self.n_states]

    def params(self, Z: np.ndarray) -> np.ndarray:
        """The parameter part of augmented vectors (last axis)."""
        return np.asarray(Z)[..., self.n_states :]

    def make_filter(self, filter_class: type, R: np.ndarray, **kwargs: Any) -> KalmanFilterBase:
        """``filter_class(fx, hx, Q, R, x0, P0, forgetting=..., **kwargs)`` for this model."""
        return filter_class(
            self.fx, self.hx, self.Q, R, self.x0, self.P0, forgetting=self.forgetting, **kwargs
        )


def augment_with_parameters(
    fx: Callable[[np.ndarray, Any, np.ndarray], np.ndarray],
    hx: Callable[[np.ndarray, np.ndarray], np.ndarray],
    Q: np.ndarray,
    x0: np.ndarray,
    P0: np.ndarray,
    theta0: np.ndarray,
    P_theta0: np.ndarray,
    *,
    Q_theta: np.ndarray | None = None,
    forgetting: float | None = None,
) -> AugmentedModel:
    """Augment a model with parameters that follow a random walk and/or are forgotten.

    The parameters obey θ⁺ = θ + w with w ~ N(0, Q_theta); with ``forgetting = lam`` the filter
    also divides their marginal covariance by lam before every prediction (recursive least
    squares with forgetting), so that a parameter that jumps (a fault) is re-learnt.

    Parameters
    ----------
    fx : callable
        ``fx(X, u, Theta)`` with X of shape (k, n) and Theta (k, p), returning (k, n).
    hx : callable
        ``hx(X, Theta)`` returning (k, m).
    Q, x0, P0 : array_like
        Process noise, initial estimate and covariance of the plant state.
    theta0, P_theta0 : array_like
        Initial estimate (p,) and covariance (p, p) of the parameters.
    Q_theta : array_like, optional
        Random-walk covariance (p, p) of the parameters; zero by default.
    forgetting : float, optional
        Forgetting factor in (0, 1].

    Returns
    -------
    AugmentedModel
    """
    x0 = np.atleast_1d(np.asarray(x0, dtype=float))
    theta0 = np.atleast_1d(np.asarray(theta0, dtype=float))
    n, p = x0.size, theta0.size
    P_theta0 = np.atleast_2d(np.asarray(P_theta0, dtype=float))
    Q_theta = np.zeros((p, p)) if Q_theta is None else np.atleast_2d(np.asarray(Q_theta, float))
    for name, matrix, size in (("Q", Q, n), ("P0", P0, n), ("P_theta0", P_theta0, p)):
        if np.shape(matrix) != (size, size):
            raise ValueError(f"{name} must have shape ({size}, {size}), got {np.shape(matrix)}")
    if Q_theta.shape != (p, p):
        raise ValueError(f"Q_theta must have shape ({p}, {p}), got {Q_theta.shape}")

    def fx_augmented(Z: np.ndarray, u: Any) -> np.ndarray:
        Z = np.asarray(Z)
        theta = Z[..., n:]
        return np.concatenate([fx(Z[..., :n], u, theta), theta], axis=-1)

    def hx_augmented(Z: np.ndarray) -> np.ndarray:
        Z = np.asarray(Z)
        return hx(Z[..., :n], Z[..., n:])

    return AugmentedModel(
        fx=fx_augmented,
        hx=hx_augmented,
        Q=block_diag(np.asarray(Q, dtype=float), Q_theta),
        x0=np.concatenate([x0, theta0]),
        P0=block_diag(np.asarray(P0, dtype=float), P_theta0),
        n_states=n,
        n_params=p,
        forgetting=None if forgetting is None else (np.arange(n, n + p), float(forgetting)),
    )
