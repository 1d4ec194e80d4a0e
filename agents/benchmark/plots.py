"""Plots of the benchmark: costs with intervals, trajectories, learning curves."""

import csv
import itertools
import json
import math
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from agents.benchmark.registry import family_of
from agents.benchmark.report import summary_rows
from agents.benchmark.spec import PolicySpec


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
        (len(family_of(r["record"]["env_id"]).overlay(r["trajectory"])[1]) for r in with_traj),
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
            x_label, panels = family_of(env_id).overlay(r["trajectory"])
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
