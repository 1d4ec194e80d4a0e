"""Environment families: what the benchmark needs to know about each environment id."""

from collections.abc import Callable
from dataclasses import dataclass

import gymnasium as gym

from agents.benchmark.spec import FILTER_KINDS, Scenario
from controllers.evaluation import Episode


@dataclass
class EnvFamily:
    """What the benchmark needs to know about one environment.

    Attributes
    ----------
    scenarios : callable
        ``scenarios(env_id) -> dict[name, Scenario]``.
    make_env : callable
        ``make_env(env_id, env_kwargs, filtered) -> env``: the environment a policy runs on,
        the measured one (``filtered``) for the kinds behind the filter, else the one whose
        observation is the full state.
    builders : dict
        ``kind -> build(env, **options)`` for the model-based kinds it supports.
    make_filter : callable or None
        ``make_filter(env) -> factory`` of fresh filters for :class:`FilterInTheLoop`, on the
        measured environment; None if the family has no filter.
    episode_metrics : callable
        ``episode_metrics(env, episode) -> dict``: ``success`` and the task metrics.
    task_metrics : dict
        ``record key -> table header`` of the task metrics averaged across episodes.
    control_period_s : callable
        ``control_period_s(env) -> float``: the wall-clock deadline of one decision.
    trajectory : callable
        ``trajectory(episode) -> dict`` of arrays kept for the overlay plot: ``"time"``,
        ``"state"`` and whatever else ``overlay`` needs.
    overlay : callable
        ``overlay(trajectory) -> (x label, {y label: (x, y)})``: the panels of the plot.
    filter_kinds : tuple of str
        The kinds whose policy acts behind the filter: :data:`FILTER_KINDS`, and any other
        kind that runs on the measured environment (the F-15's baseline).
    oracle : callable or None
        ``oracle(env, episode) -> (cost or nan, success)``: the best cost from this episode's
        start, using the episode as a guess.
    """

    scenarios: Callable[[str], dict]
    make_env: Callable[[str, dict, bool], gym.Env]
    builders: dict
    make_filter: Callable | None
    episode_metrics: Callable
    task_metrics: dict[str, str]
    control_period_s: Callable
    trajectory: Callable[[Episode], dict]
    overlay: Callable[[dict], tuple]
    filter_kinds: tuple[str, ...] = FILTER_KINDS
    oracle: Callable | None = None


ENV_FAMILIES: dict[str, EnvFamily] = {}


def register_env_family(env_id: str, family: EnvFamily) -> None:
    """Make ``env_id`` benchmarkable."""
    ENV_FAMILIES[env_id] = family


def family_of(env_id: str) -> EnvFamily:
    """The registered family of ``env_id``."""
    if env_id not in ENV_FAMILIES:
        raise ValueError(f"no benchmark family for {env_id!r}; known: {sorted(ENV_FAMILIES)}")
    return ENV_FAMILIES[env_id]


def scenarios(env_id: str) -> dict[str, Scenario]:
    """The benchmark scenarios of ``env_id`` by name."""
    return family_of(env_id).scenarios(env_id)
