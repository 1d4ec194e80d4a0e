"""Observation wrappers the RL agents are trained with (declared per env in agents/configs)."""

import gymnasium as gym
import numpy as np

__all__ = ["TimeFeature", "time_feature"]


def time_feature(steps_taken, max_steps: int):
    """Remaining fraction of the episode, 1 at reset falling to 0 at the time limit.

    The tether and F-15 tasks end at a fixed time with a terminal cost, so without it the
    optimal action is not a function of the observation alone.
    """
    return 1.0 - np.asarray(steps_taken, dtype=np.float64) / max_steps


class TimeFeature(gym.ObservationWrapper):
    """Append :func:`time_feature` to a Box observation.

    Parameters
    ----------
    env : gym.Env
        An environment whose episodes last at most ``max_steps`` steps.
    max_steps : int, optional
        Default: the env's ``n_steps`` attribute (the tether tasks) or its spec's
        ``max_episode_steps``.
    """

    def __init__(self, env: gym.Env, max_steps: int | None = None):
        super().__init__(env)
        if max_steps is None:
            max_steps = getattr(env.unwrapped, "n_steps", None) or env.spec.max_episode_steps
        if not max_steps:
            raise ValueError("TimeFeature needs max_steps (the env declares no episode length)")
        self.max_steps = int(max_steps)
        low = np.append(env.observation_space.low, 0.0)
        high = np.append(env.observation_space.high, 1.0)
        self.observation_space = gym.spaces.Box(low, high, dtype=env.observation_space.dtype)
        self._steps = 0

    def reset(self, **kwargs):
        self._steps = 0
        return super().reset(**kwargs)

    def step(self, action):
        self._steps += 1
        return super().step(action)

    def observation(self, observation):
        feature = time_feature(self._steps, self.max_steps)
        return np.append(observation, feature).astype(self.observation_space.dtype)


def centered_action(agent_action, center):
    """Map an agent's action in [-1, 1] onto the env's [-1, 1] so that 0 lands on ``center``.

    Piecewise linear and monotone: -1 -> -1, 0 -> center, +1 -> +1.
    """
    a = np.asarray(agent_action, dtype=np.float64)
    return np.where(a >= 0.0, center + a * (1.0 - center), center + a * (1.0 + center))


class CenteredAction(gym.ActionWrapper):
    """Let the agent's zero action mean ``center`` in the env's normalised action space.

    A Gaussian policy starts around zero; for the tether, zero is a tension of u_max / 2 = 4,
    which reels in fast enough to tumble the subsatellite within a tenth of an orbit. Centring
    on the hold tension (u = 3 at Lambda = 1: ``center = tension_to_action(3) = -0.25``) lets the
    agent start from a surviving policy. The env, its objective and its action set are unchanged.
    """

    def __init__(self, env: gym.Env, center: float):
        super().__init__(env)
        if not -1.0 < center < 1.0:
            raise ValueError(f"center must lie strictly inside (-1, 1), got {center}")
        self.center = float(center)

    def action(self, action):
        return centered_action(action, self.center).astype(self.env.action_space.dtype)
