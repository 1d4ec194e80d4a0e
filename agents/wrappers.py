"""Wrappers the RL agents are trained with (declared per env in agents/configs).

Two kinds. *Agent-side* wrappers (:class:`TimeFeature`, :class:`CenteredAction`) are part of the
agent: :class:`agents.training.AgentPolicy` reproduces them itself, so a trained agent acts on
the environment's own observations and actions. Every other configured wrapper
(:class:`FilteredObservation`, the F-15's ``PrivilegedObservation``) is *environment-side*: it
defines what the agent observes, and the agent is evaluated on the environment with those
wrappers applied (:data:`AGENT_SIDE_WRAPPERS`).
"""

import importlib
from collections.abc import Sequence

import gymnasium as gym
import numpy as np

from controllers.filters.base import FilterStats
from controllers.in_the_loop import advance_filter

__all__ = [
    "AGENT_SIDE_WRAPPERS",
    "CenteredAction",
    "FilteredObservation",
    "TimeFeature",
    "centered_action",
    "time_feature",
]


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
        dtype = env.observation_space.dtype
        low = np.append(env.observation_space.low, 0.0).astype(dtype)
        high = np.append(env.observation_space.high, 1.0).astype(dtype)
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
    center = np.asarray(center, dtype=np.float64)
    return np.where(a >= 0.0, center + a * (1.0 - center), center + a * (1.0 + center))


class CenteredAction(gym.ActionWrapper):
    """Let the agent's zero action mean ``center`` in the env's normalised action space.

    A Gaussian policy starts around zero; for the tether, zero is a tension of u_max / 2 = 4,
    which reels in fast enough to tumble the subsatellite within a tenth of an orbit. Centring
    on the hold tension (u = 3 at Lambda = 1: ``center = tension_to_action(3) = -0.25``) lets the
    agent start from a surviving policy; on the F-15, ``center="trim"`` centres every control on
    the trim action (the env's ``action_trim``). The env, its objective and its action set are
    unchanged.

    Parameters
    ----------
    env : gym.Env
        An environment with a Box action space in [-1, 1].
    center : float, sequence of floats or "trim"
        One value for every action component, one per component, or the env's trim action.
        Each must lie strictly inside (-1, 1).
    """

    def __init__(self, env: gym.Env, center: float | Sequence[float] | str):
        super().__init__(env)
        if isinstance(center, str):
            if center != "trim":
                raise ValueError(f"center must be a number, a sequence or 'trim', got {center!r}")
            center = getattr(env.unwrapped, "action_trim", None)
            if center is None:
                raise ValueError("center='trim' needs an env with an action_trim attribute")
        center = np.asarray(center, dtype=np.float64)
        if center.shape not in ((), env.action_space.shape):
            raise ValueError(
                f"center must be a scalar or have the action shape {env.action_space.shape}, "
                f"got shape {center.shape}"
            )
        if not np.all(np.abs(center) < 1.0):
            raise ValueError(f"center must lie strictly inside (-1, 1), got {center}")
        self.center = float(center) if center.ndim == 0 else center

    def action(self, action):
        return centered_action(action, self.center).astype(self.env.action_space.dtype)


class FilteredObservation(gym.Wrapper):
    """Observation = a filter's state estimate from the environment's measurements.

    Trains an agent on what it will see behind :class:`controllers.in_the_loop.FilterInTheLoop`:
    at reset a fresh filter takes the first measurement; at each step it predicts with the
    action applied and updates with the new measurement (restarting a filter that diverges),
    exactly as ``FilterInTheLoop`` does (:func:`controllers.in_the_loop.advance_filter`), so an
    agent trained here and then evaluated behind ``FilterInTheLoop`` with the same filter sees
    the same estimates.

    Parameters
    ----------
    env : gym.Env
        A measurement-observation environment (the tether's ``observation="measurement"``).
    factory : str
        Dotted name of ``factory(env) -> make_filter`` (default: the tether's square-root UKF,
        :func:`controllers.tether.estimation.tether_filter_factory`).

    Attributes
    ----------
    stats : FilterStats
        Filter counters summed over every episode (numerical fallbacks and restarts included).
    """

    def __init__(
        self, env: gym.Env, factory: str = "controllers.tether.estimation.tether_filter_factory"
    ):
        super().__init__(env)
        module, _, name = factory.rpartition(".")
        self.make_filter = getattr(importlib.import_module(module), name)(env)
        n = self.make_filter().x.shape[0]
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n,), np.float64)
        self._past_stats = FilterStats()
        self._filter = None

    @property
    def stats(self) -> FilterStats:
        current = self._filter.stats if self._filter is not None else FilterStats()
        return self._past_stats + current

    def reset(self, **kwargs):
        measurement, info = self.env.reset(**kwargs)
        if self._filter is not None:
            self._past_stats = self._past_stats + self._filter.stats
        self._filter = self.make_filter()
        self._filter.update(np.asarray(measurement, dtype=float))
        return self._filter.x.copy(), info

    def step(self, action):
        measurement, reward, terminated, truncated, info = self.env.step(action)
        self._filter = advance_filter(
            self._filter, self.make_filter, np.asarray(action), np.asarray(measurement, dtype=float)
        )
        return self._filter.x.copy(), reward, terminated, truncated, info


#: Wrappers that :class:`agents.training.AgentPolicy` reproduces itself (see the module
#: docstring); every other configured wrapper is part of the environment the agent acts on.
AGENT_SIDE_WRAPPERS = (TimeFeature, CenteredAction)
