"""One benchmark episode: the policy of a spec, the environment of a task, the record of metrics."""

import json
import math
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.benchmark.registry import family_of, scenarios
from agents.benchmark.spec import TIMING_FIELDS, EpisodeTask, PolicySpec, Scenario
from agents.policy import PRETRAINED_DIR
from agents.training import ALGORITHMS, EVAL_SEEDS
from controllers.evaluation import TimedPolicy, latency_summary, policy_diagnostics, rollout
from tether_env.envs.episode_end import ended_in_loss


def filter_available() -> bool:
    """Whether the filter-in-the-loop kinds can run (controllers.in_the_loop and the tether
    filter model, controllers.tether.estimation, import)."""
    try:
        from controllers.in_the_loop import FilterInTheLoop  # noqa: F401
        from controllers.tether import tether_filter_factory  # noqa: F401
    except ImportError:
        return False
    return True


#: The environment-side wrappers an RL run may record (``metadata.json``'s
#: ``environment_wrappers``) and how the benchmark reproduces each on the environment's own
#: samples: the F-15 family's environment is the privileged layout, the ``+filter`` kinds run
#: the agent behind ``FilterInTheLoop`` (the filter FilteredObservation trains with), and a
#: zero-order hold becomes :class:`agents.wrappers.HeldAction` around the agent.
REPRODUCED_WRAPPERS = (
    "agents.wrappers.ActionRepeat",
    "agents.wrappers.FilteredObservation",
    "controllers.f15.PrivilegedObservation",
)


def _check_recorded_wrappers(path: str | Path) -> None:
    """ValueError if the run at ``path`` recorded an environment-side wrapper the benchmark
    cannot reproduce (:data:`REPRODUCED_WRAPPERS`)."""
    from agents.policy import resolve_run
    from agents.training import _wrapper_specs

    metadata = json.loads((resolve_run(path) / "metadata.json").read_text())
    recorded = list(_wrapper_specs(metadata.get("environment_wrappers", [])))
    unknown = [name for name, _ in recorded if name not in REPRODUCED_WRAPPERS]
    if unknown:
        raise ValueError(
            f"the run {path} was trained behind {unknown}, which the benchmark does not "
            f"reproduce (it reproduces {list(REPRODUCED_WRAPPERS)})"
        )


def _load_rl_policy(path: str | Path) -> Any:
    """The agent of the run at ``path`` as a policy on the environment's own samples: its
    recorded action repeats held on the policy side."""
    from agents.policy import load_agent

    _check_recorded_wrappers(path)
    return load_agent(path, on_samples=True)


def decision_latencies(policy: TimedPolicy) -> np.ndarray:
    """The latencies (seconds) of ``policy``'s decisions: every call, except the calls in which
    a :class:`agents.wrappers.HeldAction` inside it (behind a filter or not) held its action."""
    from agents.wrappers import HeldAction

    latency = np.asarray(policy.latency, dtype=float)
    inner, seen = policy.policy, set()
    while inner is not None and id(inner) not in seen:
        if isinstance(inner, HeldAction):
            return latency[np.asarray(inner.decided, dtype=bool)]
        seen.add(id(inner))
        inner = getattr(inner, "policy", None)  # FilterInTheLoop's wrapped policy
    return latency


def build_policy(spec: PolicySpec, env) -> Any:
    """The policy of ``spec`` for ``env`` (for the kinds behind the filter ``env`` is the
    measured environment and the wrapped policy sees the filter's estimates). An RL agent
    trained behind :class:`agents.wrappers.ActionRepeat` keeps its decision rate through
    :class:`agents.wrappers.HeldAction` (inside the filter, which sees every sample)."""
    family = family_of(env.spec.id)
    base_kind = spec.kind.removesuffix("+filter")
    if base_kind == "rl":
        policy = _load_rl_policy(spec.path)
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


def make_env(task: EpisodeTask) -> gym.Env:
    """The environment of ``task`` (the measured one for the kinds behind the filter)."""
    family = family_of(task.env_id)
    kwargs = {**task.scenario.env_kwargs, **task.env_kwargs}
    return family.make_env(task.env_id, kwargs, task.policy.kind in family.filter_kinds)


def run_episode(task: EpisodeTask) -> dict:
    """Play one benchmark episode.

    Returns
    -------
    dict
        ``"record"``: the flat metrics (identification, ``cost`` = -return, ``success``, the
        violation counts ``slack_steps``, ``negative_tension_requests``, ``clipped_actions``,
        ``lost`` (the episode ended in a failure: :func:`~tether_env.envs.episode_end.
        ended_in_loss`) and ``termination_reason``, the family's task metrics, the latency of
        ``predict`` per decision ``latency_ms_median`` / ``_p95`` / ``_max``,
        ``decisions`` (the calls in which the policy decided, not held, its action),
        ``deadline_misses`` (latency > the control period in wall seconds), ``solver_failures``,
        ``fallbacks``, ``train_timesteps``, ``train_samples`` and ``train_wall_s`` (an RL
        run's training cost from its metadata.json: decisions, environment samples, wall
        seconds; 0 otherwise), ``oracle_cost`` (NaN unless computed, or if the
        oracle failed: ``oracle_failed``) and ``wall_s``);
        ``"latency_ms"``: every decision's latency; ``"trajectory"`` (if asked): the family's
        (tether: times, states and applied tensions; F-15: times, states and commands).
    """
    family = family_of(task.env_id)
    started = time.perf_counter()
    env = make_env(task)
    policy = TimedPolicy(build_policy(task.policy, env))
    episode = rollout(env, policy, seed=task.seed)
    latency_ms = 1e3 * decision_latencies(policy)
    diagnostics = policy_diagnostics(policy.policy)
    latency = latency_summary(latency_ms)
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
        "lost": ended_in_loss(last),
        "termination_reason": last["termination_reason"],
        "slack_steps": int(sum(bool(i.get("slack", False)) for i in steps)),
        "negative_tension_requests": int(
            sum(bool(i.get("negative_tension_requested", False)) for i in steps)
        ),
        "clipped_actions": int(sum(bool(i.get("action_clipped", False)) for i in steps)),
        **family.episode_metrics(env, episode),
        "latency_ms_median": latency["median"],
        "latency_ms_p95": latency["p95"],
        "latency_ms_max": latency["max"],
        "decisions": int(latency_ms.size),
        "deadline_misses": int(np.sum(latency_ms > 1e3 * family.control_period_s(env))),
        "solver_failures": diagnostics.solver_failures,
        "fallbacks": diagnostics.fallbacks,
        "oracle_cost": math.nan,
        "oracle_failed": False,
    }
    if task.policy.path is not None:
        metadata = json.loads((Path(task.policy.path) / "metadata.json").read_text())
        # A run continued from another (init_from) counts the source's decisions after the
        # checkpoint it started from too: every decision trained, not the agent's step counter.
        source = metadata.get("init_from", {})
        extra = source.get("timesteps", 0) - source.get(
            "agent_timesteps", source.get("timesteps", 0)
        )
        record["train_timesteps"] = int(metadata["timesteps"]) + int(extra)
        # Runs trained before samples were counted acted on every sample.
        record["train_samples"] = int(metadata.get("samples", metadata["timesteps"]))
        record["train_wall_s"] = float(metadata["wall_s"])
    else:
        record["train_timesteps"], record["train_samples"], record["train_wall_s"] = 0, 0, 0.0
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
