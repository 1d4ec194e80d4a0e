"""Wrappers the RL agents are trained with (declared per env in agents/configs).

Two kinds. *Agent-side* wrappers (:class:`TimeFeature`, :class:`CenteredAction`) are part of the
agent: :class:`agents.training.AgentPolicy` reproduces them itself, so a trained agent acts on
the environment's own observations and actions. Every other configured wrapper
(:class:`FilteredObservation`, :class:`ActionRepeat`, the F-15's ``PrivilegedObservation``) is
*environment-side*: it defines what the agent observes or how often it decides, and the agent is
evaluated on the environment with those wrappers applied (:data:`AGENT_SIDE_WRAPPERS`). Since
evaluation applies the agent-side wrappers outermost, a configuration lists every
environment-side wrapper before the agent-side ones.

The benchmark runs every policy on the environment's own samples; it reproduces an
:class:`ActionRepeat` on the policy side with :class:`HeldAction` (as it reproduces
:class:`FilteredObservation` with ``FilterInTheLoop``).
"""

import importlib
import math
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from controllers.evaluation import Diagnostics, policy_diagnostics
from controllers.filters.base import FilterStats
from controllers.in_the_loop import advance_filter

__all__ = [
    "AGENT_SIDE_WRAPPERS",
    "ActionRepeat",
    "CenteredAction",
    "FilteredObservation",
    "HeldAction",
    "TimeFeature",
    "centered_action",
    "decision_steps",
    "time_feature",
]


class ActionRepeat(gym.Wrapper):
    """Zero-order hold: the agent decides every ``repeat`` samples of the environment.

    A *decision* is one call of :meth:`step`: the action is applied unchanged for ``repeat``
    consecutive steps of the wrapped environment (its own samples, at its own control rate),
    and the agent observes only the observation after the last of them. The reward of a
    decision is the sum of the held steps' rewards, added in step order, so an episode's return
    is the return of the same trajectory stepped sample by sample (-J of the objective the
    model-based controllers are scored on): the decision rate changes what the agent can do,
    not what it is scored on.

    Episode end: the hold stops at the first held step that terminates or truncates, and that
    step's ``terminated`` and ``truncated`` are returned, so the last decision of an episode may
    hold for fewer than ``repeat`` steps; an episode of ``n_steps`` samples has
    ``ceil(n_steps / repeat)`` decisions (:func:`decision_steps`).

    ``info`` is that of the last held step, with ``info["held_steps"]``, the number of steps
    held, and ``info["step_cost"]``, the held steps' ``step_cost`` summed (when the environment
    reports one; NaN if any of them is NaN). Observation and action spaces are unchanged.

    Parameters
    ----------
    env : gym.Env
        The environment, stepped once per sample.
    repeat : int
        Samples per decision (1: every sample, the wrapper changes nothing but ``info``).
    """

    def __init__(self, env: gym.Env, repeat: int):
        super().__init__(env)
        if isinstance(repeat, bool) or not isinstance(repeat, int | np.integer) or repeat < 1:
            raise ValueError(f"repeat must be a positive integer, got {repeat!r}")
        self.repeat = int(repeat)

    def step(self, action):
        total_reward, step_cost, held = 0.0, 0.0, 0
        terminated = truncated = False
        while held < self.repeat and not (terminated or truncated):
            observation, reward, terminated, truncated, info = self.env.step(action)
            held += 1
            total_reward += float(reward)
            if step_cost is not None and "step_cost" in info:
                step_cost += info["step_cost"]
            else:
                step_cost = None
        info = dict(info, held_steps=held)
        if step_cost is not None:
            info["step_cost"] = step_cost
        return observation, total_reward, terminated, truncated, info


def decision_steps(env: gym.Env, n_steps: int) -> int:
    """Decisions in an episode of ``n_steps`` samples of ``env``'s innermost environment:
    ``ceil(n_steps / repeat)`` through each :class:`ActionRepeat` in its wrapper chain."""
    repeats = []
    while isinstance(env, gym.Wrapper):
        if isinstance(env, ActionRepeat):
            repeats.append(env.repeat)
        env = env.env
    for repeat in reversed(repeats):  # innermost hold first
        n_steps = math.ceil(n_steps / repeat)
    return int(n_steps)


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
        An environment whose episodes last at most ``max_steps`` steps (of ``env``: decisions
        when it holds its actions with :class:`ActionRepeat`).
    max_steps : int, optional
        Default: the env's ``n_steps`` attribute (the tether tasks and the F-15) or its spec's
        ``max_episode_steps``, in samples, converted to decisions through every
        :class:`ActionRepeat` of the wrapper chain (:func:`decision_steps`).
    """

    def __init__(self, env: gym.Env, max_steps: int | None = None):
        super().__init__(env)
        if max_steps is None:
            samples = getattr(env.unwrapped, "n_steps", None) or env.spec.max_episode_steps
            max_steps = decision_steps(env, samples) if samples else None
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
        if decision_steps(env, 2) != 2:
            # The filter predicts one sample per step: it must see every sample.
            raise ValueError(
                "FilteredObservation must wrap the environment before ActionRepeat "
                "(the filter steps once per sample); list it first in the wrappers"
            )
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


class HeldAction:
    """:class:`ActionRepeat` on the policy side: ``policy`` decides every ``repeat`` calls and
    its action is returned unchanged in between, so an agent trained behind ``ActionRepeat``
    runs on the environment's own samples (one call per sample, as the benchmark and
    ``FilterInTheLoop`` run every policy) along the same trajectory.

    One environment at a time (``controllers.evaluation.rollout``): the hold restarts at every
    ``episode_start``.

    Parameters
    ----------
    policy
        Anything with SB3's ``predict(observation, state, episode_start, deterministic)``.
    repeat : int
        Calls per decision.

    Attributes
    ----------
    decided : list of bool
        For every call so far, whether ``policy`` was called (a decision) or the action held.
    """

    def __init__(self, policy: Any, repeat: int):
        if isinstance(repeat, bool) or not isinstance(repeat, int | np.integer) or repeat < 1:
            raise ValueError(f"repeat must be a positive integer, got {repeat!r}")
        self.policy, self.repeat = policy, int(repeat)
        self.decided: list[bool] = []
        self._held = 0
        self._action = None
        self._state = None

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        start = episode_start is not None and bool(np.all(episode_start))
        decide = start or self._action is None or self._held >= self.repeat
        if decide:
            self._action, self._state = self.policy.predict(
                observation, state=state, episode_start=episode_start, deterministic=deterministic
            )
            self._held = 0
        self._held += 1
        self.decided.append(decide)
        return self._action, self._state

    def diagnostics(self) -> Diagnostics:
        """The held policy's diagnostics (``controllers.evaluation.policy_diagnostics``)."""
        return policy_diagnostics(self.policy)


#: Wrappers that :class:`agents.training.AgentPolicy` reproduces itself (see the module
#: docstring); every other configured wrapper is part of the environment the agent acts on.
AGENT_SIDE_WRAPPERS = (TimeFeature, CenteredAction)
