"""Run a policy with SB3's ``predict`` interface through one Gymnasium episode and keep
everything a benchmark needs, and time its decisions.

Policies that can fail in ways an episode's return does not show (a solver that did not
converge, a filter that was repaired or restarted) report it through one small protocol,
:class:`ReportsDiagnostics`: a ``diagnostics()`` method returning :class:`Diagnostics`.
"""

import time
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np

__all__ = [
    "Diagnostics",
    "Episode",
    "ReportsDiagnostics",
    "TimedPolicy",
    "latency_summary",
    "policy_diagnostics",
    "rollout",
]


class Diagnostics(NamedTuple):
    """Counters of a policy's numerical trouble so far: ``solver_failures`` (decisions whose
    solve failed) and ``fallbacks`` (decisions or filter steps that fell back to something
    safe: a previous plan, a repaired covariance, a restarted filter)."""

    solver_failures: int = 0
    fallbacks: int = 0

    def __add__(self, other: "Diagnostics") -> "Diagnostics":
        return Diagnostics(
            self.solver_failures + other.solver_failures, self.fallbacks + other.fallbacks
        )


@runtime_checkable
class ReportsDiagnostics(Protocol):
    """A policy that counts its numerical trouble."""

    def diagnostics(self) -> Diagnostics: ...


def policy_diagnostics(policy: Any) -> Diagnostics:
    """The diagnostics of ``policy``; zeros for a policy that has none to report (an RL agent,
    a feedback law)."""
    return policy.diagnostics() if isinstance(policy, ReportsDiagnostics) else Diagnostics()


def latency_summary(milliseconds) -> dict[str, float]:
    """Median, 95th percentile and maximum of decision latencies in ms."""
    ms = np.asarray(milliseconds, dtype=float)
    return {
        "median": float(np.median(ms)),
        "p95": float(np.percentile(ms, 95)),
        "max": float(ms.max()),
    }


@dataclass
class Episode:
    """One episode: ``observations`` (T+1 rows, the first from reset), ``actions`` and
    ``rewards`` (T rows), the ``infos`` of reset and of every step, and how it ended."""

    observations: list = field(default_factory=list)
    actions: list = field(default_factory=list)
    rewards: list = field(default_factory=list)
    infos: list = field(default_factory=list)
    terminated: bool = False
    truncated: bool = False

    @property
    def episode_return(self) -> float:
        return float(np.sum(self.rewards))

    def info_array(self, key: str) -> np.ndarray:
        """``info[key]`` of reset and every step, stacked."""
        return np.array([info[key] for info in self.infos])


def rollout(env, policy, *, seed: int | None = None, options: dict | None = None) -> Episode:
    """Play one episode of ``env`` with ``policy.predict(obs, episode_start=...)``."""
    observation, info = env.reset(seed=seed, options=options)
    episode = Episode(observations=[observation], infos=[info])
    start = True
    while not (episode.terminated or episode.truncated):
        action, _ = policy.predict(observation, episode_start=start, deterministic=True)
        start = False
        observation, reward, episode.terminated, episode.truncated, info = env.step(action)
        episode.observations.append(observation)
        episode.actions.append(action)
        episode.rewards.append(float(reward))
        episode.infos.append(info)
    return episode


class TimedPolicy:
    """Wraps any ``predict`` and records its wall latency per call (seconds), so that every
    policy kind, RL inference and a filter in front of it included, is timed the same way.

    Attributes
    ----------
    policy
        The wrapped policy.
    latency : list of float
        Wall seconds of every ``predict`` so far, in call order.
    """

    def __init__(self, policy: Any):
        self.policy = policy
        self.latency: list[float] = []

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        start = time.perf_counter()
        result = self.policy.predict(
            observation, state=state, episode_start=episode_start, deterministic=deterministic
        )
        self.latency.append(time.perf_counter() - start)
        return result
