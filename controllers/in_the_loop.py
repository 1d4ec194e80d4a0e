"""Wrap any policy with an estimator: measurement -> filter -> estimate -> policy -> action."""

from collections.abc import Callable
from typing import Any

import numpy as np

from controllers.evaluation import Diagnostics, policy_diagnostics
from controllers.filters.base import FilterDivergence, FilterStats, KalmanFilterBase

__all__ = ["DIVERGENCES", "FilterInTheLoop", "advance_filter"]

DIVERGENCES = (FilterDivergence, np.linalg.LinAlgError)
"""What a filter raises when it cannot go on: non-finite model values, an unrepairable
covariance."""


def advance_filter(
    filt: KalmanFilterBase,
    make_filter: Callable[[], KalmanFilterBase],
    action: Any,
    measurement: np.ndarray,
) -> KalmanFilterBase:
    """One in-the-loop step: predict with the action applied, update with the new measurement.

    A filter that diverges on the way (:data:`DIVERGENCES`) is replaced by a fresh one from
    ``make_filter`` that takes this measurement as its first: the policy keeps acting on an
    estimate (a poor one for a few steps) instead of the episode ending in an exception. The
    fresh filter carries the diverged one's counters on, plus one ``restarts``.

    Returns
    -------
    filter
        The filter to use from now on: ``filt`` itself unless it diverged.
    """
    try:
        filt.predict(action)
        filt.update(measurement)
        return filt
    except DIVERGENCES:
        fresh = make_filter()
        fresh.stats = filt.stats + FilterStats(restarts=1)
        fresh.update(measurement)
        return fresh


class FilterInTheLoop:
    """SB3-style ``PolicyPredictor`` that estimates the state before a wrapped policy acts.

    Each call treats the observation as a measurement. Per vectorised sub-environment (one row
    of a batched observation) it keeps one filter: where ``episode_start`` is true (and on the
    first call) it makes a fresh filter, whose ``x0``/``P0`` is the prior of the first
    measurement, and updates it; otherwise it predicts with the action it returned last for that
    row, then updates (:func:`advance_filter`: a filter that diverges is restarted from the
    measurement and counted in ``stats.restarts``). The wrapped policy sees the estimate, optionally
    followed by the diagonal of its covariance, in place of the observation.

    Parameters
    ----------
    policy : PolicyPredictor
        Anything with ``predict(observation, state, episode_start, deterministic)``: the
        receding-horizon controller or an SB3 model.
    make_filter : callable
        ``make_filter() -> filter``; called once per sub-environment and episode.
    include_variance : bool
        Hand ``[x, diag(P)]`` to the policy instead of ``x``.

    Attributes
    ----------
    filters : list of filters
        The current filter of each sub-environment.
    estimates, variances : ndarray, shape (n_envs, n)
        Current estimates and the diagonals of their covariances.
    stats : FilterStats
        Counters summed over every filter this wrapper made, including those of past episodes.
    """

    def __init__(
        self,
        policy: Any,
        make_filter: Callable[[], KalmanFilterBase],
        *,
        include_variance: bool = False,
    ):
        if not callable(getattr(policy, "predict", None)):
            raise ValueError("policy must have a predict(observation, ...) method")
        if not callable(make_filter):
            raise ValueError("make_filter must be callable")
        self.policy = policy
        self.make_filter = make_filter
        self.include_variance = include_variance
        self.filters: list[KalmanFilterBase] = []
        self._last_action: np.ndarray | None = None
        self._past_stats = FilterStats()

    @property
    def estimates(self) -> np.ndarray:
        return np.array([f.x for f in self.filters])

    @property
    def variances(self) -> np.ndarray:
        return np.array([np.diagonal(f.P) for f in self.filters])

    @property
    def stats(self) -> FilterStats:
        total = self._past_stats
        for f in self.filters:
            total = total + f.stats
        return total

    def diagnostics(self) -> Diagnostics:
        """The filters' fallbacks (repairs and restarts) and the wrapped policy's own."""
        return Diagnostics(fallbacks=self.stats.fallbacks) + policy_diagnostics(self.policy)

    def reset(self) -> None:
        """Forget every filter; the next call starts a new episode in every sub-environment."""
        for f in self.filters:
            self._past_stats = self._past_stats + f.stats
        self.filters = []
        self._last_action = None

    def predict(
        self,
        observation: np.ndarray,
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Update the filters with ``observation`` and return the wrapped policy's action.

        Parameters
        ----------
        observation : ndarray, shape (m,) or (n_envs, m)
            The measurement of each sub-environment.
        state : optional
            Hidden state of the wrapped policy, passed through.
        episode_start : array_like of bool, shape (n_envs,), optional
            Where true, that sub-environment starts a new episode.
        deterministic : bool
            Passed to the wrapped policy.

        Returns
        -------
        action, state
            As returned by the wrapped policy.
        """
        observation = np.asarray(observation, dtype=float)
        single = observation.ndim == 1
        measurements = observation[None] if single else observation
        if measurements.ndim != 2:
            raise ValueError(
                f"observation must have shape (m,) or (n_envs, m), got {observation.shape}"
            )
        n_envs = measurements.shape[0]
        starts = self._episode_starts(episode_start, n_envs)
        for i, z in enumerate(measurements):
            if starts[i]:
                self._start_episode(i)
                self.filters[i].update(z)
                continue
            self.filters[i] = advance_filter(
                self.filters[i], self.make_filter, self._last_action[i], z
            )
        inputs = self.estimates
        if self.include_variance:
            inputs = np.hstack([inputs, self.variances])
        action, state = self.policy.predict(
            inputs[0] if single else inputs,
            state=state,
            episode_start=episode_start,
            deterministic=deterministic,
        )
        action_rows = np.array(action, copy=True)
        self._last_action = action_rows[None] if single else action_rows
        return action, state

    def _episode_starts(self, episode_start: np.ndarray | None, n_envs: int) -> np.ndarray:
        if self.filters and len(self.filters) != n_envs:
            raise ValueError(
                f"observation has {n_envs} rows but the wrapper runs {len(self.filters)} "
                "sub-environments; call reset() to change their number"
            )
        if episode_start is None:
            starts = np.zeros(n_envs, dtype=bool)
        else:
            starts = np.asarray(episode_start, dtype=bool).reshape(-1)
            if starts.size != n_envs:
                raise ValueError(f"episode_start must have {n_envs} entries, got {starts.size}")
        if not self.filters:
            self.filters = [None] * n_envs
            starts = np.ones(n_envs, dtype=bool)
        return starts

    def _start_episode(self, i: int) -> None:
        if self.filters[i] is not None:
            self._past_stats = self._past_stats + self.filters[i].stats
        self.filters[i] = self.make_filter()
