"""Head-to-head benchmark: model-based policies against RL agents on the same episodes.

One episode is an :class:`EpisodeTask`: (environment id, :class:`Scenario`, :class:`PolicySpec`,
evaluation seed). Every piece of it is plain data, so a task can be shipped to a worker process
or a Ray task; the worker builds the environment and the policy from it, plays the episode with
:func:`controllers.evaluation.rollout` and returns a flat record of metrics (see
:func:`run_episode`). Everything random is seeded from the task, so the records do not depend on
which backend ran them (only the timing fields, :data:`TIMING_FIELDS`, do).

:func:`summarise` aggregates the records across seeds (bootstrap 95 % confidence intervals with
a fixed bootstrap seed; for RL the interquartile mean across training seeds) into the JSON
layout of issue 8; :func:`markdown_table`, :func:`write_csv` and the ``plot_*`` functions write
the reports.

:func:`parallel_map` runs the episodes (:func:`run_tasks`) or RL training runs
(:func:`train_runs`, e.g. an algorithm's training seeds) on a local process pool or on Ray.

Environments plug in through :class:`EnvFamily` (scenarios, the environment each kind runs
on, policy builders, filter, task metrics, trajectory plot, oracle): the two tether
environments and the F-15 are registered here; another plant registers its own with
:func:`register_env_family`.

Policy kinds: ``"rhc"`` (receding horizon on the full state), ``"rhc+filter"`` (the same behind
the square-root UKF on the measured environment), ``"baseline"`` (a stabilising feedback law),
``"rl"`` (an SB3 agent loaded with :func:`agents.training.load_agent`) and ``"rl+filter"`` (the
agent behind the filter on the measured environment). On the tether the full state is the
environment's observation and the measured environment is ``observation="measurement"``; on the
F-15 the full state is the true state and fault (:class:`~controllers.f15_control.
PrivilegedObservation`, the layout of the filter's estimate), the measured environment is the
sensor one, and the baseline, the fault-unaware LQR, also runs behind the filter.
"""

import csv
import itertools
import json
import math
import time
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from scipy import stats

import tether_env  # noqa: F401  (registers the environments)
from agents.training import ALGORITHMS, EVAL_SEEDS, load_config
from controllers.evaluation import Episode, TimedPolicy, rollout
from controllers.f15_metrics import EPISODE_TIME_S, FAULTS, ONSET_S, episode_metrics, fault_onset

__all__ = [
    "BOOTSTRAP_SEED",
    "F15_ID",
    "KINDS",
    "PRETRAINED_DIR",
    "TIMING_FIELDS",
    "EnvFamily",
    "EpisodeTask",
    "PolicySpec",
    "Scenario",
    "TrainingJob",
    "deterministic_part",
    "discover_agents",
    "episode_tasks",
    "f15_scenario",
    "filter_available",
    "markdown_table",
    "parallel_map",
    "register_env_family",
    "run_episode",
    "run_tasks",
    "run_training_job",
    "scenarios",
    "summarise",
    "summary_rows",
    "to_json",
    "train_runs",
    "with_filter",
    "write_csv",
]

KINDS = ("rhc", "rhc+filter", "baseline", "rl", "rl+filter")
RL_KINDS = ("rl", "rl+filter")
FILTER_KINDS = ("rhc+filter", "rl+filter")
PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"
BOOTSTRAP_SEED = 8
"""Seed of the bootstrap resampling: the confidence intervals are reproducible."""
N_BOOTSTRAP = 2000
TIMING_FIELDS = (
    "latency_ms_median",
    "latency_ms_p95",
    "latency_ms_max",
    "deadline_misses",
    "wall_s",
)
"""Record fields measured on the wall clock: the only ones that differ between runs."""
RIGID_ID = "tether_env/RigidTetherRetrieval-v0"
FLEXIBLE_ID = "tether_env/FlexibleTetherRetrieval-v0"


# ---- specifications ----------------------------------------------------------------------------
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
class Scenario:
    """Environment keyword arguments of one benchmark scenario.

    ``deterministic`` marks scenarios in which every evaluation seed gives the same episode (no
    random start, no noise, deterministic policies): the runner plays only the first seed.
    """

    name: str
    env_kwargs: dict = field(default_factory=dict)
    deterministic: bool = False


@dataclass
class EpisodeTask:
    """One benchmark episode. ``env_kwargs`` override the scenario's (e.g. a short
    ``episode_length`` for tests); ``keep_trajectory`` returns the family's trajectory too;
    ``oracle`` also solves the open-loop optimum from this episode's start (``"rhc"`` on an
    environment whose family has an oracle)."""

    env_id: str
    scenario: Scenario
    policy: PolicySpec
    seed: int
    env_kwargs: dict = field(default_factory=dict)
    keep_trajectory: bool = False
    oracle: bool = False


# ---- environment families ----------------------------------------------------------------------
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
    episode_length_key : str
        The environment's keyword of the episode length (``--episode-length``).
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
    episode_length_key: str
    filter_kinds: tuple[str, ...] = FILTER_KINDS
    oracle: Callable | None = None


ENV_FAMILIES: dict[str, EnvFamily] = {}


def register_env_family(env_id: str, family: EnvFamily) -> None:
    """Make ``env_id`` benchmarkable."""
    ENV_FAMILIES[env_id] = family


def _family(env_id: str) -> EnvFamily:
    if env_id not in ENV_FAMILIES:
        raise ValueError(f"no benchmark family for {env_id!r}; known: {sorted(ENV_FAMILIES)}")
    return ENV_FAMILIES[env_id]


def scenarios(env_id: str) -> dict[str, Scenario]:
    """The benchmark scenarios of ``env_id`` by name."""
    return _family(env_id).scenarios(env_id)


def _tether_scenarios(env_id: str) -> dict[str, Scenario]:
    """``"nominal"``: the paper's start (0, 0, 1, 0), no randomness; ``"perturbed"``: the RL
    training distribution of start states (``initial_state_std`` of agents/configs/ppo.yml)."""
    std = load_config("ppo", env_id).env_kwargs["initial_state_std"]
    return {
        "nominal": Scenario("nominal", {}, deterministic=True),
        "perturbed": Scenario("perturbed", {"initial_state_std": list(std)}),
    }


SUCCESS_TOLERANCE = 0.01
"""Success on the tether: the episode runs to its end (not terminated) and the final Lambda is
within this of Lambda_f (0.01, i.e. 200 m at L = 20 km, around the 1 km target)."""
RETRIEVED_LENGTH = 0.1
"""Retrieval time: first time Lambda < 0.1 (2 km), in orbits."""


def _tether_metrics(env, episode: Episode) -> dict:
    task = env.unwrapped
    states = episode.info_array("state")
    times = episode.info_array("time")
    lam_final = float(task.x_target[2])
    length_error = abs(float(states[-1, 2]) - lam_final)
    below = np.flatnonzero(states[:, 2] < RETRIEVED_LENGTH)
    return {
        "success": bool(episode.truncated and length_error <= SUCCESS_TOLERANCE),
        "final_length_error": length_error,
        "final_length_error_m": length_error * task.parameters.length,
        "retrieval_time_orbits": (
            float(times[below[0]] / (2.0 * math.pi)) if below.size else math.nan
        ),
        "max_abs_theta_deg": float(np.degrees(np.nanmax(np.abs(states[:, 0])))),
    }


TETHER_METRICS = {
    "final_length_error": "final dΛ",
    "retrieval_time_orbits": "t(Λ<0.1) [orbits]",
    "max_abs_theta_deg": "peak θ [deg]",
}


def _tether_env(env_id: str, env_kwargs: dict, filtered: bool) -> gym.Env:
    """The tether environment; ``observation="measurement"`` behind the filter."""
    if filtered:
        env_kwargs = {**env_kwargs, "observation": "measurement"}
    return gym.make(env_id, **env_kwargs)


def _tether_trajectory(episode: Episode) -> dict:
    return {
        "time": episode.info_array("time"),
        "state": episode.info_array("state"),
        "tension": np.array([i.get("tension", math.nan) for i in episode.infos]),
    }


def _tether_overlay(trajectory: dict) -> tuple[str, dict]:
    """Λ, θ and the applied tension against orbits."""
    orbits = trajectory["time"] / (2 * math.pi)
    state = trajectory["state"]
    return "orbits", {
        "Λ": (orbits, state[:, 2]),
        "θ [deg]": (orbits, np.degrees(state[:, 0])),
        "u": (orbits[1:], trajectory["tension"][1:]),
    }


def _tether_control_period_s(env) -> float:
    task = env.unwrapped
    return task.control_dt / task.parameters.orbit_rate


def _tether_filter(env) -> Callable:
    """The square-root UKF on the rigid model with the environment's sensors
    (:func:`controllers.tether_estimation.tether_filter_factory`, its default noise levels)."""
    from controllers.tether_estimation import tether_filter_factory

    return tether_filter_factory(env)


def _tether_oracle(env, episode: Episode) -> tuple[float, bool]:
    from controllers.tether_problems import retrieval_oracle

    states = episode.info_array("state")
    result = retrieval_oracle(
        env.unwrapped,
        states[0],
        episode.info_array("time"),
        states,
        episode.info_array("tension")[1:],
    )
    return (float(result.cost) if result.success else math.nan), bool(result.success)


def _rhc_for_tether(env, **options):
    from controllers.rhc import RecedingHorizonPolicy

    return RecedingHorizonPolicy.for_tether(env, **options)


def _baseline_for_tether(env, **options):
    from controllers.baselines import FeedbackLinearisedRetrieval

    return FeedbackLinearisedRetrieval.for_tether(env, **options)


_TETHER_BUILDERS = {"rhc": _rhc_for_tether, "baseline": _baseline_for_tether}
for _env_id, _oracle in ((RIGID_ID, _tether_oracle), (FLEXIBLE_ID, None)):
    register_env_family(
        _env_id,
        EnvFamily(
            scenarios=_tether_scenarios,
            make_env=_tether_env,
            builders=_TETHER_BUILDERS,
            make_filter=_tether_filter,
            episode_metrics=_tether_metrics,
            task_metrics=TETHER_METRICS,
            control_period_s=_tether_control_period_s,
            trajectory=_tether_trajectory,
            overlay=_tether_overlay,
            episode_length_key="episode_length",
            oracle=_oracle,
        ),
    )


F15_ID = "tether_env/F15Fault-v0"
F15_METRICS = {
    "loss_of_control": "loss of control",
    "recovery_s": "recovery [s]",
    "cost_pre_fault": "cost/step pre-fault",
    "cost_post_fault": "cost/step post-fault",
    "effort": "effort",
}


def f15_scenario(
    fault: str,
    episode_time: float = EPISODE_TIME_S,
    onset: float | Sequence[float] = ONSET_S,
) -> Scenario:
    """The left stabilator ``fault`` (a key of :data:`controllers.f15_metrics.FAULTS`) at an
    onset drawn uniformly in ``onset`` s, full sensors, ``episode_time`` s (the defaults:
    those of ``scripts/f15_control.py``; shorter ones for tests)."""
    onset = [float(onset)] * 2 if np.isscalar(onset) else [float(v) for v in onset]
    faults = [{**FAULTS[fault], "onset": onset}]
    return Scenario(
        fault, {"faults": faults, "episode_time": float(episode_time), "sensors": "full"}
    )


def _f15_scenarios(env_id: str) -> dict[str, Scenario]:
    """``"locked"`` and ``"hard_over"`` of ``scripts/f15_control.py``."""
    return {name: f15_scenario(name) for name in FAULTS}


def _f15_env(env_id: str, env_kwargs: dict, filtered: bool) -> gym.Env:
    """The sensor environment behind the filter, else the true state and fault in the
    filter's 20-component layout (what the controllers and the RL agents act on)."""
    from controllers.f15_control import PrivilegedObservation

    env = gym.make(env_id, **env_kwargs)
    return env if filtered else PrivilegedObservation(env)


def _f15_metrics(env, episode: Episode) -> dict:
    """:func:`controllers.f15_metrics.episode_metrics` as a record (NaN for a missing figure);
    success: no loss of control and recovered by the end."""
    onset = fault_onset(episode)
    figures = episode_metrics(episode, env, onset)
    record = {
        "success": not figures["lost"] and figures["recovery_s"] is not None,
        "loss_of_control": figures["lost"],
        "fault_onset_s": onset,
    }
    for key in ("recovery_s", "cost_pre_fault", "cost_post_fault", "effort"):
        record[key] = math.nan if figures[key] is None else figures[key]
    return record


def _f15_trajectory(episode: Episode) -> dict:
    return {
        "time": episode.info_array("t"),
        "state": episode.info_array("state"),
        "command": episode.info_array("command"),
    }


def _f15_overlay(trajectory: dict) -> tuple[str, dict]:
    """Roll and pitch, and the altitude error from the command, against seconds."""
    from tether_env.physics.f15 import euler_from_quaternion

    t, state = trajectory["time"], trajectory["state"]
    roll, pitch, _ = euler_from_quaternion(state[:, 6:10])
    return "time [s]", {
        "roll [deg]": (t, np.degrees(roll)),
        "pitch [deg]": (t, np.degrees(pitch)),
        "altitude error [ft]": (t, state[:, 2] - trajectory["command"][:, 2]),
    }


def _f15_filter(env) -> Callable:
    """The square-root UKF of the environment's sensors (:func:`controllers.f15_control.
    srukf_factory`), the action as its input."""
    from controllers.f15_control import srukf_factory

    return srukf_factory(env)


def _f15_model(env):
    from controllers.f15_control import LinearF15Model

    return LinearF15Model(env.unwrapped.plant, env.unwrapped.trim)


def _rhc_for_f15(env, **options):
    """``FaultAdaptiveRHC`` (``options``: its horizon, degree, ...), as in
    ``scripts/f15_control.py``."""
    from controllers.f15_control import FaultAdaptiveRHC

    return FaultAdaptiveRHC(_f15_model(env), control_dt=env.unwrapped.dt, **options)


def _baseline_for_f15(env):
    """The fault-unaware ``TrimLQRPolicy`` of the nominal model (it has no options)."""
    from controllers.f15_control import TrimLQRPolicy

    return TrimLQRPolicy(_f15_model(env))


register_env_family(
    F15_ID,
    EnvFamily(
        scenarios=_f15_scenarios,
        make_env=_f15_env,
        builders={"rhc": _rhc_for_f15, "baseline": _baseline_for_f15},
        make_filter=_f15_filter,
        episode_metrics=_f15_metrics,
        task_metrics=F15_METRICS,
        control_period_s=lambda env: env.unwrapped.dt,
        trajectory=_f15_trajectory,
        overlay=_f15_overlay,
        episode_length_key="episode_time",
        # The baseline is the script's "lqr": the fault-unaware LQR fed by the SR-UKF.
        filter_kinds=(*FILTER_KINDS, "baseline"),
    ),
)


# ---- policies ----------------------------------------------------------------------------------
def filter_available() -> bool:
    """Whether the filter-in-the-loop kinds can run (controllers.in_the_loop and the tether
    filter model, controllers.tether_estimation, import)."""
    try:
        from controllers.in_the_loop import FilterInTheLoop  # noqa: F401
        from controllers.tether_estimation import tether_filter_factory  # noqa: F401
    except ImportError:
        return False
    return True


def build_policy(spec: PolicySpec, env) -> Any:
    """The policy of ``spec`` for ``env`` (for the kinds behind the filter ``env`` is the
    measured environment and the wrapped policy sees the filter's estimates)."""
    family = _family(env.spec.id)
    base_kind = spec.kind.removesuffix("+filter")
    if base_kind == "rl":
        from agents.training import load_agent

        policy = load_agent(spec.path)
    elif base_kind in family.builders:
        policy = family.builders[base_kind](env, **spec.options)
    else:
        raise ValueError(f"{env.spec.id} has no {spec.kind!r} policy")
    if spec.kind in family.filter_kinds:
        from controllers.in_the_loop import FilterInTheLoop

        if family.make_filter is None:
            raise ValueError(f"{env.spec.id} has no filter for {spec.kind!r}")
        policy = FilterInTheLoop(policy, family.make_filter(env))
    return policy


def _solver_counts(policy) -> tuple[int, int]:
    """(solver failures, fallbacks) of a policy and of the filter in front of it."""
    failures = fallbacks = 0
    if hasattr(policy, "logs"):  # the receding-horizon controller
        failures += sum(log.failures for log in policy.logs)
        fallbacks += sum(log.fallbacks for log in policy.logs)
    if hasattr(policy, "make_filter"):  # FilterInTheLoop: repairs and restarts of its filters
        fallbacks += policy.stats.fallbacks
        inner_failures, inner_fallbacks = _solver_counts(policy.policy)
        failures += inner_failures
        fallbacks += inner_fallbacks
    return failures, fallbacks


def make_env(task: EpisodeTask) -> gym.Env:
    """The environment of ``task`` (the measured one for the kinds behind the filter)."""
    family = _family(task.env_id)
    kwargs = {**task.scenario.env_kwargs, **task.env_kwargs}
    return family.make_env(task.env_id, kwargs, task.policy.kind in family.filter_kinds)


# ---- one episode -------------------------------------------------------------------------------
def run_episode(task: EpisodeTask) -> dict:
    """Play one benchmark episode.

    Returns
    -------
    dict
        ``"record"``: the flat metrics (identification, ``cost`` = -return, ``success``, the
        violation counts ``slack_steps``, ``negative_tension_requests``, ``clipped_actions``,
        ``terminated`` and ``termination_reason``, the family's task metrics, the latency of
        ``predict`` per decision ``latency_ms_median`` / ``_p95`` / ``_max``,
        ``deadline_misses`` (latency > the control period in wall seconds), ``solver_failures``,
        ``fallbacks``, ``train_timesteps`` and ``train_wall_s`` (an RL run's training cost
        from its metadata.json; 0 otherwise), ``oracle_cost`` (NaN unless computed, or if the
        oracle failed: ``oracle_failed``) and ``wall_s``);
        ``"latency_ms"``: every decision's latency; ``"trajectory"`` (if asked): the family's
        (tether: times, states and applied tensions; F-15: times, states and commands).
    """
    family = _family(task.env_id)
    started = time.perf_counter()
    env = make_env(task)
    policy = TimedPolicy(build_policy(task.policy, env))
    episode = rollout(env, policy, seed=task.seed)
    latency_ms = 1e3 * np.asarray(policy.latency)
    failures, fallbacks = _solver_counts(policy.policy)
    last = episode.infos[-1]
    steps = episode.infos[1:]
    record = {
        "env_id": task.env_id,
        "scenario": task.scenario.name,
        "policy": task.policy.name,
        "kind": task.policy.kind,
        "algo": task.policy.algo,
        "train_seed": task.policy.train_seed,
        "seed": task.seed,
        "steps": len(episode.rewards),
        "cost": -episode.episode_return,
        "terminated": bool(episode.terminated),
        # The tether reports "termination_reason" (None), the F-15 "termination" ("").
        "termination_reason": last.get("termination_reason", last.get("termination")) or None,
        "slack_steps": int(sum(bool(i.get("slack", False)) for i in steps)),
        "negative_tension_requests": int(
            sum(bool(i.get("negative_tension_requested", False)) for i in steps)
        ),
        "clipped_actions": int(sum(bool(i.get("action_clipped", False)) for i in steps)),
        **family.episode_metrics(env, episode),
        "latency_ms_median": float(np.median(latency_ms)),
        "latency_ms_p95": float(np.percentile(latency_ms, 95)),
        "latency_ms_max": float(latency_ms.max()),
        "deadline_misses": int(np.sum(latency_ms > 1e3 * family.control_period_s(env))),
        "solver_failures": failures,
        "fallbacks": fallbacks,
        "oracle_cost": math.nan,
        "oracle_failed": False,
    }
    if task.policy.path is not None:
        metadata = json.loads((Path(task.policy.path) / "metadata.json").read_text())
        record["train_timesteps"] = int(metadata["timesteps"])
        record["train_wall_s"] = float(metadata["wall_s"])
    else:
        record["train_timesteps"], record["train_wall_s"] = 0, 0.0
    if task.oracle and family.oracle is not None:
        record["oracle_cost"], solved = family.oracle(env, episode)
        record["oracle_failed"] = not solved
    record["wall_s"] = time.perf_counter() - started
    result = {"record": record, "latency_ms": latency_ms}
    if task.keep_trajectory:
        result["trajectory"] = family.trajectory(episode)
    env.close()
    return result


def deterministic_part(record: dict) -> dict:
    """``record`` without its wall-clock fields (what must agree between runs and backends)."""
    return {key: value for key, value in record.items() if key not in TIMING_FIELDS}


# ---- task lists --------------------------------------------------------------------------------
def discover_agents(
    env_id: str, root: str | Path = PRETRAINED_DIR, algos: Sequence[str] = ALGORITHMS
) -> list[PolicySpec]:
    """RL runs shipped as ``root/<algo>/<env id with / as _>/seed<k>/`` (with a model.zip):
    kind ``"rl"``, named by the algorithm; and runs trained on the filter's estimates
    (``train.py --filter``) under ``root/filter/<algo>/...``: kind ``"rl+filter"``, named
    ``"<algo> on estimates"`` (behind ``FilterInTheLoop`` they see what they were trained on)."""
    specs = []
    for variant, kind, suffix in (("", "rl", ""), ("filter", "rl+filter", " on estimates")):
        for algo in algos:
            env_dir = Path(root) / variant / algo / env_id.replace("/", "_")
            runs = sorted(env_dir.glob("seed*/model.zip"), key=lambda p: int(p.parent.name[4:]))
            for model in runs:
                seed = int(model.parent.name[4:])
                specs.append(
                    PolicySpec(
                        algo + suffix, kind, algo=algo, path=str(model.parent), train_seed=seed
                    )
                )
    return specs


def with_filter(spec: PolicySpec) -> PolicySpec:
    """The ``+filter`` variant of an ``"rhc"`` or ``"rl"`` spec."""
    if spec.kind not in ("rhc", "rl"):
        raise ValueError(f"no filter variant of kind {spec.kind!r}")
    return PolicySpec(
        f"{spec.name}+filter",
        f"{spec.kind}+filter",
        spec.algo,
        spec.path,
        spec.train_seed,
        dict(spec.options),
    )


def episode_tasks(
    env_ids: Iterable[str],
    scenario_names: Iterable[str | Scenario],
    policies: dict[str, list[PolicySpec]],
    seeds: Sequence[int] = EVAL_SEEDS,
    *,
    env_kwargs: dict | None = None,
    oracle: bool = True,
) -> list[EpisodeTask]:
    """Every (env, scenario, policy, seed) task, the same seeds for every policy (common
    random numbers). ``scenario_names`` are names of :func:`scenarios` or :class:`Scenario`
    objects (e.g. a short :func:`f15_scenario`). ``policies[env_id]`` lists that environment's
    specs. The first seed of every (env, scenario, policy) keeps its trajectory (for the
    overlay plot); the ``"rhc"`` episodes also solve the oracle where the family has one."""
    tasks = []
    scenario_names = list(scenario_names)
    for env_id in env_ids:
        available = scenarios(env_id)
        for name in scenario_names:
            if isinstance(name, Scenario):
                scenario = name
            elif name in available:
                scenario = available[name]
            else:
                raise ValueError(f"{env_id} has no scenario {name!r}; known: {sorted(available)}")
            run_seeds = list(seeds)[:1] if scenario.deterministic else list(seeds)
            for spec in policies[env_id]:
                for i, seed in enumerate(run_seeds):
                    tasks.append(
                        EpisodeTask(
                            env_id,
                            scenario,
                            spec,
                            int(seed),
                            dict(env_kwargs or {}),
                            keep_trajectory=i == 0,
                            oracle=oracle and spec.kind == "rhc",
                        )
                    )
    return tasks


# ---- backends ----------------------------------------------------------------------------------
RAY_INSTALL_HINT = "ray is not installed: pip install 'tether-rhc[sweep]'"


def _init_worker() -> None:
    from controllers.threads import pin_single_thread

    global _THREAD_LIMITER
    _THREAD_LIMITER = pin_single_thread(torch_too=True)


def _pinned_call(function: Callable, item: Any) -> Any:
    """``function(item)`` in a worker pinned to one thread (the Ray task body)."""
    if "_THREAD_LIMITER" not in globals():
        _init_worker()
    return function(item)


def parallel_map(
    function: Callable,
    items: Sequence,
    *,
    backend: str = "local",
    workers: int = 2,
    address: str | None = None,
    progress: bool = True,
    desc: str = "tasks",
) -> list:
    """``[function(item) for item in items]`` in parallel; results in the order of ``items``.

    ``function`` must be importable by name (a module-level function) and the items picklable.

    Parameters
    ----------
    backend : {"local", "ray"}
        ``"local"``: a process pool of ``workers`` (at most 2, started by spawning, each pinned
        to one BLAS and one torch thread; 1 runs in this process, pinned the same way);
        ``"ray"``: one Ray task per item on the cluster at ``address``, or on a one-node cluster
        started here bound to 127.0.0.1 (``pip install 'tether-rhc[sweep]'``).
    progress : bool
        tqdm progress bar over the items (on stderr), labelled ``desc``.
    """
    from tqdm.auto import tqdm

    bar = tqdm(total=len(items), desc=desc, disable=not progress)
    results: list = [None] * len(items)
    if backend == "local":
        workers = max(1, min(2, int(workers)))
        if workers == 1:
            _init_worker()
            for i, item in enumerate(items):
                results[i] = function(item)
                bar.update()
        else:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor, as_completed

            context = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(workers, context, initializer=_init_worker) as pool:
                futures = {pool.submit(function, item): i for i, item in enumerate(items)}
                for future in as_completed(futures):
                    results[futures[future]] = future.result()
                    bar.update()
    elif backend == "ray":
        try:
            import ray
        except ImportError as error:
            raise RuntimeError(RAY_INSTALL_HINT) from error
        started_here = not ray.is_initialized()
        if started_here:
            if address:
                ray.init(address=address, include_dashboard=False, log_to_driver=False)
            else:
                ray.init(
                    num_cpus=max(1, int(workers)),
                    include_dashboard=False,
                    log_to_driver=False,
                    _node_ip_address="127.0.0.1",
                )
        try:
            remote = ray.remote(num_cpus=1)(_pinned_call)
            pending = {remote.remote(function, item): i for i, item in enumerate(items)}
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    results[pending.pop(ref)] = ray.get(ref)
                    bar.update()
        finally:
            if started_here:
                ray.shutdown()
    else:
        raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
    bar.close()
    return results


def run_tasks(tasks: Sequence[EpisodeTask], **backend_options: Any) -> list[dict]:
    """:func:`run_episode` of every task, in order (options: those of :func:`parallel_map`)."""
    return parallel_map(run_episode, tasks, desc="episodes", **backend_options)


@dataclass
class TrainingJob:
    """One RL training run (arguments of :func:`agents.training.train`), as plain data."""

    algo: str
    env_id: str
    seed: int
    out_dir: str
    timesteps: int | None = None
    config_path: str | None = None
    eval_freq: int = 20_000
    eval_seeds: tuple = EVAL_SEEDS[:5]
    progress_bar: bool = False


def run_training_job(job: TrainingJob) -> str:
    """Train (or resume) ``job``; returns its run directory."""
    from agents.training import train

    return str(
        train(
            job.algo,
            job.env_id,
            seed=job.seed,
            out_dir=job.out_dir,
            timesteps=job.timesteps,
            config_path=job.config_path,
            eval_freq=job.eval_freq,
            eval_seeds=job.eval_seeds,
            progress_bar=job.progress_bar,
        )
    )


def train_runs(jobs: Sequence[TrainingJob], **backend_options: Any) -> list[str]:
    """Train several runs (e.g. the training seeds of an algorithm) as parallel tasks; the
    run directories in order (options: those of :func:`parallel_map`)."""
    return parallel_map(run_training_job, jobs, desc="training runs", **backend_options)


# ---- aggregation -------------------------------------------------------------------------------
def interquartile_mean(values) -> float:
    """Mean of the middle 50 % (scipy's ``trim_mean(x, 0.25)``; with fewer than 4 values
    nothing is trimmed and it is the mean)."""
    return float(stats.trim_mean(np.asarray(values, float), 0.25))


def _estimate(groups: list[np.ndarray], rng) -> dict:
    """Point estimate and percentile 95 % bootstrap interval of a cost.

    ``groups`` holds the values of each training seed (one group for a model-based policy).
    The estimate is the interquartile mean across groups of the group means (the plain mean
    for one group). The bootstrap is hierarchical: every draw resamples the evaluation seeds
    within each group, then the groups themselves.
    """
    groups = [g for g in groups if g.size]
    if not groups:
        return {"mean": math.nan, "ci95": [math.nan, math.nan]}
    value = interquartile_mean([g.mean() for g in groups])
    if sum(g.size for g in groups) < 2:
        return {"mean": value, "ci95": [value, value]}
    within = np.stack(
        [g[rng.integers(g.size, size=(N_BOOTSTRAP, g.size))].mean(axis=1) for g in groups]
    )
    picked = rng.integers(len(groups), size=(N_BOOTSTRAP, len(groups)))
    draws = stats.trim_mean(within[picked, np.arange(N_BOOTSTRAP)[:, None]], 0.25, axis=1)
    return {"mean": value, "ci95": [float(v) for v in np.percentile(draws, [2.5, 97.5])]}


def _nanmean(values) -> float:
    values = np.asarray(values, float)
    return float(np.nanmean(values)) if np.any(np.isfinite(values)) else math.nan


def _policy_summary(results: list[dict], references: dict, rng) -> dict:
    """Aggregate of one policy's episodes (the JSON entry of issue 8, plus task metrics).

    ``references`` maps an output key to reference costs by (scenario, seed): each adds the
    paired difference cost - reference under that key (where the reference exists).
    """
    records = [r["record"] for r in results]
    first = records[0]
    train_seeds = sorted({r["train_seed"] for r in records if r["train_seed"] is not None})
    by_seed = defaultdict(list)
    for r in records:
        by_seed[r["train_seed"]].append(r)

    def groups(value: Callable) -> list[np.ndarray]:
        return [np.array([value(r) for r in rs], float) for rs in by_seed.values()]

    latency = np.concatenate([r["latency_ms"] for r in results])
    summary = {
        "kind": first["kind"],
        "algo": first["algo"],
        "cost": _estimate(groups(lambda r: r["cost"]), rng),
        "success_rate": float(np.mean([r["success"] for r in records])),
        "violations": {
            "slack_steps": int(sum(r["slack_steps"] for r in records)),
            "negative_tension_requests": int(sum(r["negative_tension_requests"] for r in records)),
            "clipped_actions": int(sum(r["clipped_actions"] for r in records)),
            "terminations": int(sum(r["terminated"] for r in records)),
        },
        "latency_ms": {
            "median": float(np.median(latency)),
            "p95": float(np.percentile(latency, 95)),
            "max": float(latency.max()),
        },
        "deadline_misses": int(sum(r["deadline_misses"] for r in records)),
        "solver_failures": int(sum(r["solver_failures"] for r in records)),
        "fallbacks": int(sum(r["fallbacks"] for r in records)),
        "oracle_failures": int(sum(r.get("oracle_failed", False) for r in records)),
        "episodes": len(records),
        "train_seeds": train_seeds,
    }
    if train_seeds:
        first_of_seed = [rs[0] for rs in by_seed.values()]
        summary["training"] = {
            "timesteps": [r["train_timesteps"] for r in first_of_seed],
            "wall_s": [r["train_wall_s"] for r in first_of_seed],
        }
    for key, reference in references.items():
        differences = groups(
            lambda r, ref=reference: r["cost"] - ref.get((r["scenario"], r["seed"]), math.nan)
        )
        differences = [d[np.isfinite(d)] for d in differences]
        if any(d.size for d in differences):
            summary[key] = _estimate(differences, rng)
            if key == "cost_minus_rhc":
                summary["beats_rhc_rate"] = float(np.mean(np.concatenate(differences) < 0.0))
    for key in _family(first["env_id"]).task_metrics:
        if key in first:
            summary[key] = _nanmean([r[key] for r in records])
    return summary


def summarise(results: Sequence[dict]) -> dict:
    """Aggregate episode results into issue 8's JSON layout.

    ``{"envs": {ENV_ID: {"policies": {NAME: entry}}}}``: each entry aggregates every episode
    of that policy on that environment (all scenarios run) and has the same entry per scenario
    under ``"scenarios"``. Paired comparisons on the same start (scenario and seed):
    ``"oracle_gap"`` = cost - the oracle's (environments with an oracle), and for every policy
    but ``"rhc"`` itself ``"cost_minus_rhc"`` (negative: better than the receding-horizon
    controller) and ``"beats_rhc_rate"``, the fraction of episodes it does better.
    """
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    by_env: dict = defaultdict(lambda: defaultdict(list))
    oracle: dict = defaultdict(dict)
    rhc: dict = defaultdict(dict)
    for result in results:
        record = result["record"]
        by_env[record["env_id"]][record["policy"]].append(result)
        start = (record["scenario"], record["seed"])
        if math.isfinite(record["oracle_cost"]):
            oracle[record["env_id"]][start] = record["oracle_cost"]
        if record["policy"] == "rhc":
            rhc[record["env_id"]][start] = record["cost"]
    out: dict = {"envs": {}}
    for env_id, policies in by_env.items():
        entries = {}
        for name, episodes in policies.items():
            references = {"oracle_gap": oracle[env_id]}
            if name != "rhc":
                references["cost_minus_rhc"] = rhc[env_id]
            entry = _policy_summary(episodes, references, rng)
            per_scenario = defaultdict(list)
            for episode in episodes:
                per_scenario[episode["record"]["scenario"]].append(episode)
            entry["scenarios"] = {
                scenario: _policy_summary(eps, references, rng)
                for scenario, eps in per_scenario.items()
            }
            entries[name] = entry
        out["envs"][env_id] = {"policies": entries}
    return out


# ---- reports -----------------------------------------------------------------------------------
def summary_rows(summary: dict) -> list[dict]:
    """One flat row per (env, scenario, policy) of :func:`summarise`'s output, the
    environment's task metrics last."""
    rows = []
    for env_id, env in summary["envs"].items():
        task_metrics = _family(env_id).task_metrics
        for name, entry in env["policies"].items():
            for scenario, s in entry["scenarios"].items():
                none = {"mean": math.nan, "ci95": [math.nan, math.nan]}
                gap = s.get("oracle_gap", none)
                vs_rhc = s.get("cost_minus_rhc", none)
                rows.append(
                    {
                        "env_id": env_id,
                        "scenario": scenario,
                        "policy": name,
                        "kind": s["kind"],
                        "episodes": s["episodes"],
                        "train_seeds": len(s["train_seeds"]),
                        "cost": s["cost"]["mean"],
                        "cost_lo": s["cost"]["ci95"][0],
                        "cost_hi": s["cost"]["ci95"][1],
                        "oracle_gap": gap["mean"],
                        "oracle_gap_lo": gap["ci95"][0],
                        "oracle_gap_hi": gap["ci95"][1],
                        "cost_minus_rhc": vs_rhc["mean"],
                        "cost_minus_rhc_lo": vs_rhc["ci95"][0],
                        "cost_minus_rhc_hi": vs_rhc["ci95"][1],
                        "beats_rhc_rate": s.get("beats_rhc_rate", math.nan),
                        "success_rate": s["success_rate"],
                        **s["violations"],
                        "latency_ms_median": s["latency_ms"]["median"],
                        "latency_ms_p95": s["latency_ms"]["p95"],
                        "latency_ms_max": s["latency_ms"]["max"],
                        "deadline_misses": s["deadline_misses"],
                        "solver_failures": s["solver_failures"],
                        "fallbacks": s["fallbacks"],
                        **{key: s.get(key, math.nan) for key in task_metrics},
                    }
                )
    return rows


def write_csv(rows: Sequence[dict], path: str | Path, columns: Sequence[str] | None = None):
    """Write dict rows as CSV (columns: ``columns`` or every row's keys in order of first
    appearance: environments have different task metrics; a missing value is empty)."""
    columns = list(columns or dict.fromkeys(key for row in rows for key in row))
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)


def _fmt(value: float, digits: int = 3) -> str:
    return "–" if not math.isfinite(value) else f"{value:.{digits}g}"


def markdown_table(summary: dict) -> str:
    """A Markdown table per environment: one row per scenario and policy."""
    lines = []
    for env_id in summary["envs"]:
        task_metrics = _family(env_id).task_metrics
        rows = [r for r in summary_rows(summary) if r["env_id"] == env_id]
        has_gap = any(math.isfinite(r["oracle_gap"]) for r in rows)
        lines += [f"### {env_id}", ""]
        header = ["scenario", "policy", "episodes", "cost [95 % CI]"]
        header += ["gap to oracle [95 % CI]"] if has_gap else []
        header += [
            "cost − rhc [95 % CI] (beats rhc)",
            "success",
            "terminated / slack / neg. / clipped",
            *task_metrics.values(),
            "latency ms med / p95 / max",
            "deadline misses",
            "failures / fallbacks",
        ]
        lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for r in rows:
            seeds = f" × {r['train_seeds']} train seeds" if r["train_seeds"] else ""
            cells = [
                r["scenario"],
                r["policy"],
                f"{r['episodes']}{seeds}",
                f"{_fmt(r['cost'], 4)} [{_fmt(r['cost_lo'], 4)}, {_fmt(r['cost_hi'], 4)}]",
            ]
            if has_gap:
                cells.append(
                    f"{_fmt(r['oracle_gap'])} [{_fmt(r['oracle_gap_lo'])}, "
                    f"{_fmt(r['oracle_gap_hi'])}]"
                )
            cells += [
                "–"
                if not math.isfinite(r["cost_minus_rhc"])
                else f"{_fmt(r['cost_minus_rhc'])} [{_fmt(r['cost_minus_rhc_lo'])}, "
                f"{_fmt(r['cost_minus_rhc_hi'])}] ({r['beats_rhc_rate']:.0%})",
                f"{r['success_rate']:.0%}",
                f"{r['terminations']} / {r['slack_steps']} / {r['negative_tension_requests']}"
                f" / {r['clipped_actions']}",
                *(_fmt(r[key]) for key in task_metrics),
                f"{_fmt(r['latency_ms_median'])} / {_fmt(r['latency_ms_p95'])} / "
                f"{_fmt(r['latency_ms_max'])}",
                str(r["deadline_misses"]),
                f"{r['solver_failures']} / {r['fallbacks']}",
            ]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
        for name, entry in summary["envs"][env_id]["policies"].items():
            # "<algo>+filter" is an "rl" policy behind the filter: the same training.
            if "training" in entry and not name.endswith("+filter"):
                steps, wall = entry["training"]["timesteps"], entry["training"]["wall_s"]
                lines.append(
                    f"- {name} training cost: {len(steps)} seeds, {np.mean(steps):,.0f} "
                    f"environment steps and {np.mean(wall) / 60:.1f} min wall time per seed"
                )
        lines.append("")
    return "\n".join(lines)


def to_json(summary: dict) -> str:
    """JSON text with NaN written as null (strict JSON)."""

    def clean(value):
        if isinstance(value, dict):
            return {k: clean(v) for k, v in value.items()}
        if isinstance(value, list | tuple):
            return [clean(v) for v in value]
        if isinstance(value, float) and not math.isfinite(value):
            return None
        return value

    return json.dumps(clean(summary), indent=2)


def task_as_dict(task: EpisodeTask) -> dict:
    """A task as JSON-ready data (for logs and reruns)."""
    return asdict(task)


# ---- plots -------------------------------------------------------------------------------------
def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_costs(summary: dict, path: str | Path) -> None:
    """Episode cost with its 95 % interval per policy: a row per environment, a column per
    scenario (log scale where the costs span more than a decade)."""
    plt = _pyplot()
    rows = summary_rows(summary)
    env_ids = list(dict.fromkeys(r["env_id"] for r in rows))
    scenario_names = list(dict.fromkeys(r["scenario"] for r in rows))
    fig, axes = plt.subplots(
        len(env_ids),
        len(scenario_names),
        figsize=(5.0 * len(scenario_names), 0.5 + 2.6 * len(env_ids)),
        squeeze=False,
    )
    for (i, env_id), (j, scenario) in itertools.product(
        enumerate(env_ids), enumerate(scenario_names)
    ):
        ax = axes[i, j]
        sub = [r for r in rows if (r["env_id"], r["scenario"]) == (env_id, scenario)]
        ax.set_title(f"{env_id.split('/')[-1]}, {scenario}", fontsize=9)
        if not sub:
            ax.set_axis_off()
            continue
        y = np.arange(len(sub))
        cost = np.array([r["cost"] for r in sub])
        err = np.abs(np.array([[r["cost_lo"], r["cost_hi"]] for r in sub]).T - cost)
        ax.errorbar(cost, y, xerr=err, fmt="o", capsize=3)
        ax.set_yticks(y, [r["policy"] for r in sub], fontsize=8)
        if np.nanmax(cost) > 10 * np.nanmin(cost):
            ax.set_xscale("log")
        ax.set_xlabel("episode cost J (95 % CI)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _best_rl(results: Sequence[dict], env_id: str, scenario: str) -> tuple | None:
    """(name, training seed) of the RL run (full state) with the lowest mean cost, or None."""
    costs = defaultdict(list)
    for r in results:
        rec = r["record"]
        if rec["env_id"] == env_id and rec["scenario"] == scenario and rec["kind"] == "rl":
            costs[(rec["policy"], rec["train_seed"])].append(rec["cost"])
    return min(costs, key=lambda k: np.mean(costs[k])) if costs else None


def plot_trajectories(results: Sequence[dict], path: str | Path) -> None:
    """The best RL run against the receding-horizon controller (first seed of the first
    scenario of each environment), one column per environment with its family's panels
    (tether: Λ, θ and tension; F-15: roll, pitch and altitude error)."""
    plt = _pyplot()
    with_traj = [r for r in results if "trajectory" in r]
    env_ids = list(dict.fromkeys(r["record"]["env_id"] for r in with_traj))
    n_rows = max(
        (len(_family(r["record"]["env_id"]).overlay(r["trajectory"])[1]) for r in with_traj),
        default=1,
    )
    fig, axes = plt.subplots(
        n_rows, len(env_ids), figsize=(5 * len(env_ids), 0.5 + 2 * n_rows), squeeze=False
    )
    for col, env_id in enumerate(env_ids):
        scenario = next(
            r["record"]["scenario"] for r in with_traj if r["record"]["env_id"] == env_id
        )
        best = _best_rl(results, env_id, scenario)
        picks = [
            r
            for r in with_traj
            if r["record"]["env_id"] == env_id
            and r["record"]["scenario"] == scenario
            and (
                r["record"]["kind"] == "rhc"
                or (best and (r["record"]["policy"], r["record"]["train_seed"]) == best)
            )
        ]
        for r in picks:
            rec = r["record"]
            label = rec["policy"] + (
                f" seed {rec['train_seed']}" if rec["train_seed"] is not None else ""
            )
            x_label, panels = _family(env_id).overlay(r["trajectory"])
            for row, (y_label, (x, y)) in enumerate(panels.items()):
                ax = axes[row, col]
                ax.plot(x, y, label=f"{label} (J={rec['cost']:.3g})" if row == 0 else None)
                ax.set_ylabel(y_label)
            axes[len(panels) - 1, col].set_xlabel(x_label)
        seed = picks[0]["record"]["seed"] if picks else "-"
        axes[0, col].set_title(f"{env_id.split('/')[-1]} ({scenario}, seed {seed})", fontsize=9)
        axes[0, col].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_learning_curves(
    specs: Sequence[PolicySpec], rhc_costs: dict[str, float], path: str | Path
) -> bool:
    """Evaluation cost against training steps of every RL run (its ``evaluations.csv``), one
    panel per environment, the receding-horizon cost on the same evaluation episodes
    (``rhc_costs[env_id]``) as a horizontal line, each run's training wall time in its legend.
    False if no run has a curve."""
    plt = _pyplot()
    curves = defaultdict(list)
    for spec in specs:
        if spec.path is None or not (Path(spec.path) / "evaluations.csv").exists():
            continue
        metadata = json.loads((Path(spec.path) / "metadata.json").read_text())
        with open(Path(spec.path) / "evaluations.csv") as handle:
            rows = list(csv.DictReader(handle))
        steps = [int(r["timesteps"]) for r in rows]
        cost = [float(r["mean_cost"]) for r in rows]
        curves[metadata["env_id"]].append((spec, steps, cost, float(metadata["wall_s"])))
    if not curves:
        return False
    fig, axes = plt.subplots(1, len(curves), figsize=(5 * len(curves), 3.5), squeeze=False)
    for ax, (env_id, runs) in zip(axes[0], curves.items(), strict=True):
        for spec, steps, cost, wall in runs:
            ax.plot(steps, cost, label=f"{spec.algo} seed {spec.train_seed} ({wall / 60:.1f} min)")
        if env_id in rhc_costs and math.isfinite(rhc_costs[env_id]):
            ax.axhline(rhc_costs[env_id], color="k", ls="--", label="receding horizon, same seeds")
        ax.set_yscale("log")
        ax.set_xlabel("training steps")
        ax.set_ylabel("evaluation cost J")
        ax.set_title(env_id.split("/")[-1], fontsize=9)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True
