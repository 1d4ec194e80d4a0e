"""The benchmark's plain data: policy specifications and episode tasks.

Scenarios are those of :mod:`tether_env.scenarios`.
"""

from dataclasses import dataclass, field

from tether_env.scenarios import Scenario

KINDS = ("rhc", "rhc+filter", "baseline", "rl", "rl+filter")
RL_KINDS = ("rl", "rl+filter")
FILTER_KINDS = ("rhc+filter", "rl+filter")
TIMING_FIELDS = (
    "latency_ms_median",
    "latency_ms_p95",
    "latency_ms_max",
    "deadline_misses",
    "wall_s",
)
"""Record fields measured on the wall clock: the only ones that differ between runs."""


@dataclass
class PolicySpec:
    """A policy as plain data; :func:`run_episode` builds it inside the worker.

    Parameters
    ----------
    name : str
        Report name. RL runs of one algorithm share a name (their training seeds differ) and
        are aggregated together.
    kind : str
        One of :data:`KINDS`.
    algo : str or None
        RL algorithm (``"ppo"``, ...); None for the model-based kinds.
    path : str or None
        RL run directory (model.zip, vecnormalize.pkl, metadata.json).
    train_seed : int or None
        RL training seed.
    options : dict
        Keyword arguments of the model-based policy's constructor (solver options for
        ``"rhc"``, gains for ``"baseline"``).
    """

    name: str
    kind: str
    algo: str | None = None
    path: str | None = None
    train_seed: int | None = None
    options: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {self.kind!r}")
        if self.kind in RL_KINDS and self.path is None:
            raise ValueError(f"an {self.kind!r} policy needs the path of its run directory")


@dataclass
class EpisodeTask:
    """One benchmark episode. ``env_kwargs`` override the scenario's (e.g. a short
    ``episode_time`` for tests); ``keep_trajectory`` returns the family's trajectory too;
    ``oracle`` also solves the open-loop optimum from this episode's start (``"rhc"`` on an
    environment whose family has an oracle)."""

    env_id: str
    scenario: Scenario
    policy: PolicySpec
    seed: int
    env_kwargs: dict = field(default_factory=dict)
    keep_trajectory: bool = False
    oracle: bool = False
