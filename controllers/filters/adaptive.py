"""Process noise switched by the filter's own innovations: quiet until the model breaks.

A filter that estimates a fault needs process noise on the fault parameters (and on the states
the fault disturbs) so that it can follow the fault when it comes; before the fault that noise
only claims an uncertainty the system does not have, and the filter is conservative (its NEES
below its χ² band). :class:`InnovationTriggeredNoise` runs a filter with a quiet process noise
``Q_quiet`` while its innovations are consistent, and switches to ``Q_alert`` at the first
update at which the normalised innovations squared (NIS) summed over the last ``window`` updates
exceeds the ``1 - false_alarm`` quantile of its χ² distribution (a windowed χ² test of the
innovations, the classical fault detector of a Kalman filter).
The alarm latches: faults here are permanent. At the alarm ``alarm_covariance`` is added to the
covariance, so that parameters learnt tightly under the quiet noise can move at once.

Both can be tuned with :func:`controllers.filters.tuning.tune_process_noise`. On the F-15
(:meth:`controllers.f15.F15EstimationModel.make_alarmed_filter`) ``Q_alert`` is the maximum
likelihood of the innovations over flights that contain the fault, ``Q_quiet`` that noise
scaled by NEES matching on their pre-fault parts; docs/filters.md has the method and what it
measures.
"""

from collections import deque
from typing import Any

import numpy as np
import scipy.stats

from controllers.filters.base import KalmanFilterBase
from controllers.filters.sigma_points import psd_factor

__all__ = ["InnovationTriggeredNoise"]


class InnovationTriggeredNoise:
    """A filter (any :class:`KalmanFilterBase`) with process noise switched by a χ² test.

    Parameters
    ----------
    filt : KalmanFilterBase
        The filter; its ``Q`` is replaced by ``Q_quiet`` at construction.
    Q_quiet : array_like, shape (n, n)
        Process noise while the innovations are consistent.
    Q_alert : array_like, shape (n, n)
        Process noise from the alarm on.
    window : int
        Updates whose NIS are summed for the test (>= 1).
    false_alarm : float
        Probability, per update of a consistent filter, that the windowed sum exceeds the
        threshold (0 < false_alarm < 1). The windowed sums overlap, so the false-alarm rate per
        unit time is at most ``false_alarm`` per update.
    alarm_covariance : array_like, shape (n, n), optional
        Added to the covariance when the alarm fires (symmetric positive semidefinite).

    Attributes
    ----------
    alarm_update : int or None
        Index of the update (counting from 0) at which the alarm fired, None before.
    window_nis, window_channels : float, int
        The NIS sum and channel count of the current window.

    Everything else (``x``, ``P``, ``Q``, ``R``, ``nis``, ``innovation``, ``innovation_cov``,
    ``stats``) is the wrapped filter's.
    """

    def __init__(
        self,
        filt: KalmanFilterBase,
        Q_quiet: np.ndarray,
        Q_alert: np.ndarray,
        *,
        window: int,
        false_alarm: float = 1e-4,
        alarm_covariance: np.ndarray | None = None,
    ):
        if not isinstance(filt, KalmanFilterBase):
            raise TypeError(f"filt must be a KalmanFilterBase, got {type(filt).__name__}")
        if int(window) != window or window < 1:
            raise ValueError(f"window must be a positive integer, got {window!r}")
        if not 0.0 < float(false_alarm) < 1.0:
            raise ValueError(f"false_alarm must lie in (0, 1), got {false_alarm!r}")
        self.filter = filt
        filt.Q = Q_alert  # validated by the filter's own setter
        self._Q_alert = filt.Q
        filt.Q = Q_quiet
        self._alarm_covariance = None
        if alarm_covariance is not None:
            extra = np.array(alarm_covariance, dtype=float)
            if extra.shape != (filt.dim_x, filt.dim_x):
                raise ValueError(
                    f"alarm_covariance must have shape ({filt.dim_x}, {filt.dim_x}), "
                    f"got {extra.shape}"
                )
            psd_factor(extra, "alarm_covariance")  # raises unless symmetric PSD
            self._alarm_covariance = 0.5 * (extra + extra.T)
        self.window = int(window)
        self.false_alarm = float(false_alarm)
        self._recent: deque[tuple[float, int]] = deque()
        self._thresholds: dict[int, float] = {}  # χ² quantiles by channel count
        self.window_nis, self.window_channels = 0.0, 0
        self.alarm_update: int | None = None
        self._updates = 0

    @property
    def alarmed(self) -> bool:
        """Whether the alarm has fired (the filter runs on ``Q_alert``)."""
        return self.alarm_update is not None

    def threshold(self, channels: int) -> float:
        """The χ² quantile a window of ``channels`` innovation channels is tested against."""
        if channels not in self._thresholds:
            self._thresholds[channels] = float(scipy.stats.chi2.isf(self.false_alarm, channels))
        return self._thresholds[channels]

    def predict(self, u: Any = None) -> None:
        """The wrapped filter's time update."""
        self.filter.predict(u)

    def update(self, z: np.ndarray) -> None:
        """The wrapped filter's measurement update, then the test on the window's NIS."""
        self.filter.update(z)
        channels = self.filter.innovation.size
        if channels == 0:
            return
        nis = float(self.filter.nis)
        self._recent.append((nis, channels))
        self.window_nis += nis
        self.window_channels += channels
        if len(self._recent) > self.window:
            old_nis, old_channels = self._recent.popleft()
            self.window_nis -= old_nis
            self.window_channels -= old_channels
        if not self.alarmed and self.window_nis > self.threshold(self.window_channels):
            self.alarm_update = self._updates
            self.filter.Q = self._Q_alert
            if self._alarm_covariance is not None:
                self.filter.P = self.filter.P + self._alarm_covariance
        self._updates += 1

    @property
    def x(self) -> np.ndarray:
        """The wrapped filter's state estimate (settable, as on the filter)."""
        return self.filter.x

    @x.setter
    def x(self, value: np.ndarray) -> None:
        self.filter.x = value

    def __getattr__(self, name: str):
        # Only reached for names this wrapper does not define: the wrapped filter's.
        if name == "filter":
            raise AttributeError(name)
        return getattr(self.filter, name)
