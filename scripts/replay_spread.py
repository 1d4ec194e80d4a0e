"""Measure how far the benchmark's figures move under one-ulp perturbations.

Replays the final evaluation of every shipped agent (agents/pretrained) and the benchmark's
tether rows (receding horizon, baseline, the agents, with and without the filter) unperturbed
and with the start state or the first action moved by one unit in the last place
(:mod:`agents.benchmark.spread`), and writes ``<out>/replay_spread.md`` (and ``.json``). A
figure whose
perturbed means span more than 1 % of it is flagged chaotic: another machine's last-bit
differences move it as much.

    python scripts/replay_spread.py --quick          # one agent, two benchmark rows, < 2 min
    python scripts/replay_spread.py --workers 2      # everything (about 30 min on 2 cores)
    python scripts/replay_spread.py --references agents/pretrained/replay_references.json
"""

import argparse
import json
import os
import sys
from pathlib import Path

from agents import benchmark as bench
from agents.benchmark import spread, spread_report
from agents.benchmark.pages import command_line, provenance, replace_block
from agents.training import EVAL_SEEDS

QUICK_RUN = "td3/tether_env_FlexibleTetherRetrieval-v0/seed1"
TETHER_IDS = (bench.RIGID_ID, bench.FLEXIBLE_ID)


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="docs/results", help="output directory")
    parser.add_argument("--quick", action="store_true", help="one agent and two rows (< 2 min)")
    parser.add_argument(
        "--perturbations", type=int, default=4, help="one-ulp perturbations per seed (default 4)"
    )
    parser.add_argument(
        "--bench-perturbations",
        type=int,
        default=2,
        help="one-ulp perturbations per seed of the benchmark rows (default 2)",
    )
    parser.add_argument(
        "--bench-seeds",
        type=int,
        default=2,
        help="evaluation seeds of the benchmark rows (default 2, as make demo)",
    )
    parser.add_argument("--workers", type=int, default=1, help="processes (at most 2)")
    parser.add_argument("--no-agents", action="store_true", help="skip the shipped evaluations")
    parser.add_argument("--no-benchmark", action="store_true", help="skip the benchmark rows")
    parser.add_argument(
        "--references",
        default=None,
        help="also write the shipped runs' replay references (tests/test_pretrained.py) here",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--readme",
        type=Path,
        default=None,
        help="rewrite this README's block on the chaotic figures (between its spread markers)",
    )
    parser.add_argument(
        "--summary-only",
        action="store_true",
        help="measure nothing: rewrite the README block from <out>/replay_spread.json",
    )
    return parser.parse_args(argv)


def header(argv: list[str]) -> list[str]:
    """The report's provenance lines: command, date, machine, library versions."""
    blas = {k: os.environ[k] for k in ("OPENBLAS_CORETYPE", "MKL_CBWR") if k in os.environ}
    return [
        "# Replay spread of the benchmark's figures",
        "",
        provenance(command_line(__file__, argv)),
        f"- BLAS / MKL environment: {blas or 'defaults'}",
        "",
        "Each row is replayed unperturbed and under each perturbation: the start state moved by",
        "one float64 ulp (`x0[k]±1`) or the first action by one ulp of its dtype (`a0[k]±1`,",
        "float32 for the agents), one component at a time, on every seed. *perturbed min/max/std*:",
        "of the perturbed mean costs; *range / mean*: (max - min) of all the means over the",
        "unperturbed one; *first step parted*: first step at which a perturbed state differs",
        f"by more than {spread.DIVERGENCE_RTOL:g} relative. *chaotic*: range / mean >",
        f"{spread.CHAOTIC_THRESHOLD:.0%}. Recorded mean: the evaluation the run recorded for the",
        "checkpoint it ships (its evaluations.csv, 6 significant digits); the benchmark rows have",
        "none here (see README).",
    ]


def plan(args: argparse.Namespace) -> list[spread.SpreadItem]:
    count = 2 if args.quick else args.perturbations
    seeds = EVAL_SEEDS[: args.bench_seeds]
    if args.quick:
        items = [] if args.no_agents else [spread.SpreadItem(count, run=QUICK_RUN)]
        if not args.no_benchmark:
            items += [
                spread.SpreadItem(count, seeds, None, bench.FLEXIBLE_ID, "nominal", spec)
                for spec in (
                    bench.PolicySpec("baseline", "baseline"),
                    bench.PolicySpec("rhc", "rhc"),
                )
            ]
        return items
    items = []
    if not args.no_agents:
        runs = sorted(p.parent for p in bench.PRETRAINED_DIR.glob("**/seed*/model.zip"))
        items += [
            spread.SpreadItem(count, run=str(r.relative_to(bench.PRETRAINED_DIR))) for r in runs
        ]
    if not args.no_benchmark:
        items += spread_report.benchmark_items(TETHER_IDS, seeds, args.bench_perturbations)
    return items


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = parse_args(argv)
    out = Path(args.out)
    if args.summary_only:
        if args.readme is None:
            sys.exit("--summary-only rewrites the README block: give --readme")
        _write_readme(args.readme, json.loads((out / "replay_spread.json").read_text()))
        return 0
    items = plan(args)
    results = bench.parallel_map(
        spread_report.measure_item,
        items,
        workers=args.workers,
        progress=not args.no_progress,
        desc="replays",
    )
    out.mkdir(parents=True, exist_ok=True)
    rows = [r["row"] for r in results]
    (out / "replay_spread.md").write_text(spread_report.markdown_report(rows, header(argv)))
    (out / "replay_spread.json").write_text(json.dumps(rows, indent=2))
    print(f"wrote {out / 'replay_spread.md'}")
    if args.references:
        references = {
            item.run: result["prefix"]
            for item, result in zip(items, results, strict=True)
            if item.run is not None
        }
        Path(args.references).write_text(json.dumps(references, indent=1) + "\n")
        print(f"wrote {args.references}")
    if args.readme is not None:
        _write_readme(args.readme, rows)
    return 0


def _write_readme(readme: Path, rows: list[dict]) -> None:
    block = spread_report.readme_summary(rows)
    text = replace_block(
        readme.read_text(), block, spread_report.SPREAD_START, spread_report.SPREAD_END
    )
    readme.write_text(text)
    print(f"wrote the chaotic figures into {readme}")


if __name__ == "__main__":
    raise SystemExit(main())
