"""Sigma-point and extended Kalman filters with one interface (batched model calls).

- :class:`SquareRootUKF`: square-root sigma-point filter, QR time update and downdate-free
  measurement update (see docs/filters.md).
- :class:`UnscentedKalmanFilter`: the covariance-form UKF it must equal.
- :class:`ExtendedKalmanFilter`: analytic or batched numerical Jacobians, Joseph form.
- :func:`augment_with_parameters`: joint state and parameter estimation.
- :class:`InnovationTriggeredNoise`: process noise switched by a χ² test of the innovations.
"""

from controllers.filters.adaptive import InnovationTriggeredNoise
from controllers.filters.augmented import AugmentedModel, augment_with_parameters
from controllers.filters.base import (
    FilterDivergence,
    FilterStats,
    KalmanFilterBase,
    SigmaPointFilterBase,
)
from controllers.filters.ekf import ExtendedKalmanFilter
from controllers.filters.sigma_points import (
    SigmaWeights,
    psd_factor,
    scaled_weights,
    sigma_points,
    tria,
)
from controllers.filters.srukf import SquareRootUKF
from controllers.filters.ukf import UnscentedKalmanFilter

__all__ = [
    "AugmentedModel",
    "ExtendedKalmanFilter",
    "FilterDivergence",
    "FilterStats",
    "InnovationTriggeredNoise",
    "KalmanFilterBase",
    "SigmaPointFilterBase",
    "SigmaWeights",
    "SquareRootUKF",
    "UnscentedKalmanFilter",
    "augment_with_parameters",
    "psd_factor",
    "scaled_weights",
    "sigma_points",
    "tria",
]
