"""Reports of a summary: rows, CSV, markdown, JSON."""

import csv
import json
import math
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np

from agents.benchmark.registry import family_of
from agents.benchmark.spec import EpisodeTask


def summary_rows(summary: dict) -> list[dict]:
    """One flat row per (env, scenario, policy) of :func:`summarise`'s output, the
    environment's task metrics last."""
    rows = []
    for env_id, env in summary["envs"].items():
        task_metrics = family_of(env_id).task_metrics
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
                        "decisions_per_episode": s["decisions_per_episode"],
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
        task_metrics = family_of(env_id).task_metrics
        rows = [r for r in summary_rows(summary) if r["env_id"] == env_id]
        has_gap = any(math.isfinite(r["oracle_gap"]) for r in rows)
        lines += [f"### {env_id}", ""]
        header = ["scenario", "policy", "episodes", "cost [95 % CI]"]
        header += ["gap to oracle [95 % CI]"] if has_gap else []
        header += [
            "cost − rhc [95 % CI] (beats rhc)",
            "success",
            "lost / slack / neg. / clipped",
            *task_metrics.values(),
            "decisions / episode",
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
                f"{r['losses']} / {r['slack_steps']} / {r['negative_tension_requests']}"
                f" / {r['clipped_actions']}",
                *(_fmt(r[key]) for key in task_metrics),
                f"{r['decisions_per_episode']:.0f}",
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
                training = entry["training"]
                steps, wall = training["timesteps"], training["wall_s"]
                lines.append(
                    f"- {name} training cost: {len(steps)} seeds, {np.mean(steps):,.0f} "
                    f"decisions ({np.mean(training['samples']):,.0f} environment samples) and "
                    f"{np.mean(wall) / 60:.1f} min wall time per seed"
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


HEADLINE_SCENARIO = {"tether_env/F15Fault-v0": "hard_over"}
"""The scenario a headline row shows (default ``"perturbed"``: the randomised tether starts)."""


def headline_rows(summary: dict) -> dict[str, str]:
    """One markdown row per environment of ``summary``: the RHC, the best RL policy (lowest
    cost) and the baseline, each with its 95 % interval, and the RL policy's training cost."""

    def cell(entry) -> str:
        if entry is None:
            return "–"
        cost = entry["cost"]
        return f"{_fmt(cost['mean'], 4)} [{_fmt(cost['ci95'][0], 4)}, {_fmt(cost['ci95'][1], 4)}]"

    rows = {}
    for env_id, env in summary["envs"].items():
        scenario = HEADLINE_SCENARIO.get(env_id, "perturbed")
        by_name = {
            name: entry["scenarios"][scenario]
            for name, entry in env["policies"].items()
            if scenario in entry["scenarios"]
        }
        by_kind = {entry["kind"]: entry for entry in by_name.values()}
        rl = {n: e for n, e in by_name.items() if e["kind"] in ("rl", "rl+filter")}
        best = min(rl, key=lambda n: rl[n]["cost"]["mean"], default=None)
        training = "–"
        if best is not None and "training" in rl[best]:
            samples, wall = rl[best]["training"]["samples"], rl[best]["training"]["wall_s"]
            training = (
                f"{int(np.median(samples)):,} samples, {np.median(wall) / 60:.1f} min "
                f"(median of {len(samples)} seeds)"
            )
        rows[env_id] = (
            f"| {env_id.split('/')[-1]} | {scenario} | {cell(by_kind.get('rhc'))} | "
            + (f"{best} {cell(rl[best])}" if best else "–")
            + f" | {cell(by_kind.get('baseline'))} | {training} |"
        )
    return rows


HEADLINE_HEADER = (
    "| environment | scenario | RHC | best RL | baseline | RL training cost |\n"
    "|---|---|---|---|---|---|"
)


def headline_table(summary: dict, previous: str = "") -> str:
    """The README's headline table: the rows of ``summary``'s environments, and the rows of
    ``previous`` (the table as it stands) for environments this summary did not run."""
    rows = {}
    for line in previous.splitlines():
        if line.startswith("| ") and not line.startswith(("| environment", "|---")):
            rows[line.split(" | ")[0].removeprefix("| ")] = line
    for env_id, row in headline_rows(summary).items():
        rows[env_id.split("/")[-1]] = row
    return "\n".join([HEADLINE_HEADER, *rows.values()])
