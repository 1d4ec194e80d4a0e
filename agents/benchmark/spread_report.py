"""What the replay spread gives the rest of the project: the references the shipped agents'
replay test compares against, the benchmark's rows to measure, and the report.

See :mod:`agents.benchmark.spread` for the measurement itself.
"""

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from agents import benchmark as bench
from agents.benchmark.spread import (
    CHAOTIC_THRESHOLD,
    Spread,
    SpreadItem,
    evaluation_of,
    measure_spread,
    perturbations,
    sizes,
)
from controllers.evaluation import Episode

__all__ = [
    "SPREAD_END",
    "SPREAD_START",
    "readme_summary",
    "measure_item",
    "PREFIX_RTOL",
    "agreeing_steps",
    "benchmark_items",
    "markdown_report",
    "replay_reference",
    "step_costs",
]


PREFIX_RTOL = 1e-4
"""Relative tolerance of a replayed episode's per-step costs against its recorded prefix: the
agents act in float32, and one float32 ulp of an action (6e-8) moves a step's control cost by
a few 1e-7 from the first step on."""
PREFIX_MARGIN = 100.0
"""The recorded prefix ends before any measured perturbation moves a per-step cost by more
than ``PREFIX_RTOL / PREFIX_MARGIN``."""
PREFIX_MAX_STEPS = 100
"""Longest recorded prefix (a different agent is told apart within a few steps)."""
ROUNDING_RTOL = 5e-6
"""Half a unit of the sixth significant digit of evaluations.csv, relative (at most)."""
SPREAD_MARGIN = 10.0
"""A shipped run's mean-cost tolerance is ``ROUNDING_RTOL + SPREAD_MARGIN`` times its
measured relative range."""


def step_costs(episode: Episode) -> np.ndarray:
    """The per-step costs (negated rewards) of an episode."""
    return -np.asarray(episode.rewards, dtype=np.float64)


def agreeing_steps(a: np.ndarray, b: np.ndarray, rtol: float) -> int:
    """Number of leading entries of ``a`` and ``b`` equal within ``rtol`` relative to
    ``abs(a)`` (the common length if all are)."""
    n = min(len(a), len(b))
    bad = np.flatnonzero(~(np.abs(a[:n] - b[:n]) <= rtol * np.abs(a[:n])))
    return int(bad[0]) if bad.size else n


def replay_reference(spread: Spread) -> dict:
    """What a test of a shipped run compares against (``spread`` measured with its episodes
    kept): the first evaluation seed's per-step costs over the steps on which every measured
    perturbation of every seed agreed within ``PREFIX_RTOL / PREFIX_MARGIN`` (at most
    :data:`PREFIX_MAX_STEPS`), and the mean-cost tolerance ``ROUNDING_RTOL + SPREAD_MARGIN *
    relative range``."""
    n_plan = len(spread.perturbations)
    episodes = [spread.episodes[i * n_plan : (i + 1) * n_plan] for i in range(len(spread.steps))]
    steps = PREFIX_MAX_STEPS
    for per_seed in episodes:
        reference = step_costs(per_seed[0])
        for other in per_seed[1:]:
            agreed = agreeing_steps(reference, step_costs(other), PREFIX_RTOL / PREFIX_MARGIN)
            steps = min(steps, agreed)
    return {
        "eval_seed": int(spread.evaluation.seeds[0]),
        "step_costs": [float(c) for c in step_costs(episodes[0][0])[:steps]],
        "prefix_rtol": PREFIX_RTOL,
        "agreement_rtol": PREFIX_RTOL / PREFIX_MARGIN,
        "relative_range": spread.relative_range,
        "cost_rtol": ROUNDING_RTOL + SPREAD_MARGIN * spread.relative_range,
    }


def benchmark_items(
    env_ids: Sequence[str], seeds: Sequence[int], count: int, root: str | Path | None = None
) -> list[SpreadItem]:
    """The benchmark's rows on ``env_ids`` (every scenario; the receding horizon and the
    baseline, with and without the filter where the family has it, and every shipped agent as
    :func:`agents.benchmark.discover_agents` finds it, the state-trained ones also behind the
    filter)."""
    items = []
    for env_id in env_ids:
        specs = [
            bench.PolicySpec("rhc", "rhc"),
            bench.PolicySpec("rhc+filter", "rhc+filter"),
            bench.PolicySpec("baseline", "baseline"),
        ]
        agents = bench.discover_agents(env_id, *(() if root is None else (root,)))
        specs += agents + [bench.with_filter(s) for s in agents if s.kind == "rl"]
        for scenario in bench.scenarios(env_id):
            items += [SpreadItem(count, list(seeds), None, env_id, scenario, s) for s in specs]
    return items


REPORT_COLUMNS = {
    "policy": "policy",
    "scenario": "scenario",
    "seeds": "seeds",
    "perturbations": "perturbations",
    "recorded": "recorded mean",
    "replayed": "replayed mean",
    "perturbed_min": "perturbed min",
    "perturbed_max": "perturbed max",
    "perturbed_std": "perturbed std",
    "relative_range": "range / mean",
    "max_episode_relative_difference": "max episode rel. diff.",
    "first_divergence_step": "first step parted (1e-9)",
    "chaotic": "chaotic",
}


def _cell(value) -> str:
    if value is None:
        return "never"
    if isinstance(value, bool):
        return "**yes**" if value else "no"
    if isinstance(value, float):
        return "–" if not math.isfinite(value) else f"{value:.8g}"
    return str(value)


def markdown_report(rows: Sequence[dict], header: Sequence[str]) -> str:
    """The report: ``header`` lines, then a table per environment of :meth:`Spread.row`
    rows."""
    lines = [*header, ""]
    for env_id in dict.fromkeys(r["env_id"] for r in rows):
        lines += [f"### {env_id}", ""]
        lines.append("| " + " | ".join(REPORT_COLUMNS.values()) + " |")
        lines.append("|" + "---|" * len(REPORT_COLUMNS))
        for r in (r for r in rows if r["env_id"] == env_id):
            lines.append("| " + " | ".join(_cell(r[k]) for k in REPORT_COLUMNS) + " |")
        lines.append("")
    return "\n".join(lines)


def measure_item(item: SpreadItem) -> dict:
    """:func:`measure_spread` of ``item`` under ``item.count`` one-ulp perturbations:
    ``{"row": Spread.row(), "prefix": ...}``, with ``"prefix"`` (the reference of a shipped
    run, see :func:`replay_reference`) for a run."""
    evaluation = evaluation_of(item)
    n_state, n_action = sizes(evaluation)
    spread = measure_spread(
        evaluation, perturbations(item.count, n_state, n_action), keep_episodes=item.run is not None
    )
    result = {"row": spread.row()}
    if item.run is not None:
        result["prefix"] = replay_reference(spread)
    return result


SPREAD_START = "<!-- spread:start -->"
SPREAD_END = "<!-- spread:end -->"


def readme_summary(rows: Sequence[dict]) -> str:
    """The README's lines on which figures are chaotic: per environment, scenario and policy
    (training seeds together), the largest relative range of the perturbed means, for the chaotic
    ones, and the largest range among the rest."""
    groups: dict = {}
    for r in rows:
        key = (r["env_id"].split("/")[-1], r["scenario"], r["policy"].split(" seed ")[0])
        groups[key] = max(groups.get(key, 0.0), float(r["relative_range"]))
    chaotic = {k: v for k, v in groups.items() if v > CHAOTIC_THRESHOLD}
    stable = max((v for k, v in groups.items() if k not in chaotic), default=math.nan)
    lines = [
        "A one-ulp change of the start state or of the first action (what another CPU or BLAS",
        f"build can make) moves these figures by more than {CHAOTIC_THRESHOLD:.0%}: they are "
        "chaotic, and a",
        "table's value is one draw of a spread:",
        "",
    ]
    lines += [
        f"- {env}, {scenario}, `{policy}`: up to {value:.0%} of a training seed's mean cost"
        for (env, scenario, policy), value in sorted(chaotic.items())
    ]
    lines += [
        "",
        f"Every other figure moves by at most {stable:.1e} of its value. Per row:",
        "[docs/results/replay_spread.md](docs/results/replay_spread.md) "
        "(`scripts/replay_spread.py`).",
    ]
    return "\n".join(lines)
