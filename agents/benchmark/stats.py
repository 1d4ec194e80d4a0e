"""Aggregation of episode records: bootstrap confidence intervals, interquartile means."""

import math
from collections import defaultdict
from collections.abc import Callable, Sequence

import numpy as np
from scipy import stats

from agents.benchmark.registry import family_of
from controllers.evaluation import latency_summary

BOOTSTRAP_SEED = 8
"""Seed of the bootstrap resampling: the confidence intervals are reproducible."""
N_BOOTSTRAP = 2000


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
    """Aggregate of one policy's episodes (its JSON entry, with the task metrics).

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
            "losses": int(sum(r["lost"] for r in records)),
        },
        "latency_ms": latency_summary(latency),
        "decisions_per_episode": float(np.mean([r["decisions"] for r in records])),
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
            "samples": [r["train_samples"] for r in first_of_seed],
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
    for key in family_of(first["env_id"]).task_metrics:
        if key in first:
            summary[key] = _nanmean([r[key] for r in records])
    return summary


def summarise(results: Sequence[dict]) -> dict:
    """Aggregate episode results into one JSON layout.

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
