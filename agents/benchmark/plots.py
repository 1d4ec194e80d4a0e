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
from agents.training import PROJECT_ROOT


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


REFERENCE_LINES = {"rhc": ("receding horizon", "k", "--"), "baseline": ("baseline law", "0.5", ":")}
"""Label, colour and line style of each reference cost in :func:`plot_learning_curves`."""


def learning_curve(run: str | Path, up_to_timesteps: int | None = None) -> tuple[list, list]:
    """(environment samples, mean evaluation cost) of each row of the run's
    ``evaluations.csv``, up to ``up_to_timesteps`` decisions if given."""
    with open(Path(run) / "evaluations.csv") as handle:
        rows = list(csv.DictReader(handle))
    if up_to_timesteps is not None:
        rows = [r for r in rows if int(r["timesteps"]) <= up_to_timesteps]
    # Runs trained before samples were counted acted on every sample.
    samples = [int(r.get("samples") or r["timesteps"]) for r in rows]
    return samples, [float(r["mean_cost"]) for r in rows]


def earlier_stage_curve(run: str | Path) -> tuple[list, list] | None:
    """The learning curve of the run that ``run`` started from (``init_from``), up to the
    checkpoint it started from; None for a run started from scratch (or whose source is not
    there). Its samples continue into ``run``'s, its episodes are the source's own."""
    source = json.loads((Path(run) / "metadata.json").read_text()).get("init_from")
    if source is None or not (PROJECT_ROOT / source["path"] / "evaluations.csv").exists():
        return None
    return learning_curve(PROJECT_ROOT / source["path"], source["agent_timesteps"])


def plot_learning_curves(
    specs: Sequence[PolicySpec],
    reference_costs: dict[tuple[str, str], dict[str, float]],
    path: str | Path,
) -> bool:
    """Evaluation cost against environment samples of every RL run (its ``evaluations.csv``):
    one panel per environment (rows) and algorithm (columns), the receding-horizon controller's
    and the baseline law's cost on the same evaluation episodes
    (``reference_costs[env_id, algo][kind]``, kinds ``"rhc"`` and ``"baseline"``) as horizontal
    lines, each run's training wall time in its legend, a dot on the checkpoint a run ships
    (selected on the tuning seeds). A run started from another continues that run's curve,
    drawn faint (:func:`earlier_stage_curve`: scored on the source's evaluation episodes, to
    which the horizontal lines do not apply). False if no run has a curve."""
    plt = _pyplot()
    curves = defaultdict(list)
    for spec in specs:
        if spec.path is None or not (Path(spec.path) / "evaluations.csv").exists():
            continue
        metadata = json.loads((Path(spec.path) / "metadata.json").read_text())
        key = (metadata["env_id"], spec.algo)
        selected = metadata.get("selected")
        mark = None if selected is None else (selected["samples"], selected["eval_cost"])
        curves[key].append(
            (
                spec,
                learning_curve(spec.path),
                earlier_stage_curve(spec.path),
                float(metadata["wall_s"]),
                mark,
            )
        )
    if not curves:
        return False
    env_ids = list(dict.fromkeys(env_id for env_id, _ in curves))
    algos = list(dict.fromkeys(algo for _, algo in curves))
    fig, axes = plt.subplots(
        len(env_ids),
        len(algos),
        figsize=(4.5 * len(algos), 3.2 * len(env_ids)),
        squeeze=False,
        sharey="row",
    )
    for row, env_id in enumerate(env_ids):
        for col, algo in enumerate(algos):
            ax = axes[row, col]
            earlier_label = "faint: the run it started from (its own episodes)"
            for spec, curve, earlier, wall, mark in curves.get((env_id, algo), []):
                (line,) = ax.plot(*curve, label=f"seed {spec.train_seed} ({wall / 60:.1f} min)")
                if earlier is not None:
                    ax.plot(*earlier, color=line.get_color(), alpha=0.35, lw=1, label=earlier_label)
                    earlier_label = None
                if mark is not None:  # the shipped checkpoint, chosen on the tuning seeds
                    ax.plot(*mark, "o", color=line.get_color(), ms=4)
            for kind, value in reference_costs.get((env_id, algo), {}).items():
                if math.isfinite(value):
                    label, color, style = REFERENCE_LINES[kind]
                    ax.axhline(value, color=color, ls=style, label=f"{label} {value:.3g}")
            ax.set_yscale("log")
            ax.set_xlabel("environment samples")
            ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
            ax.set_ylabel("evaluation cost")
            ax.set_title(f"{env_id.split('/')[-1]}: {algo}", fontsize=9)
            ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True
