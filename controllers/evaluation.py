"""Run a policy with SB3's ``predict`` interface through one Gymnasium episode and keep
everything a benchmark needs."""

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Episode", "rollout"]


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
