"""A small hyperparameter search on training seeds, its results written beside the configs.

Each variant of ``agents/configs/search.yml`` (keyed by environment id, then algorithm, then
variant name) is the algorithm's entry in ``agents/configs/<algo>.yml`` with the variant's keys
replaced. Every variant trains on the search's training seed(s) (default 100, disjoint from the
shipped agents' seeds 0-4) and is scored on agents.training.TUNING_SEEDS, starts drawn from the
training distribution and disjoint from the evaluation seeds the benchmark reports: the
evaluation seeds never choose a hyperparameter. Writes
``agents/configs/search/<algo>_<env>.csv`` (one row per variant and evaluation) and a markdown
summary ``.md`` (final and best cost per variant, decisions, samples, wall time).

    python scripts/search.py --algo sac --env tether_env/RigidTetherRetrieval-v0
    python scripts/search.py --algo td3 --env tether_env/RigidTetherRetrieval-v0 --timesteps 60000
    python scripts/search.py --algo td3 --env tether_env/RigidTetherRetrieval-v0 --report-only

A variant whose run already exists resumes (to the config's or --timesteps' decisions);
--report-only rewrites the pages from the runs as they stand, training nothing. --variant trains
only the variants named; the others' rows come from their runs or, where those are gone, from
the existing CSV, so a search can grow one variant at a time:

    python scripts/search.py --algo td3 --env tether_env/RigidTetherRetrieval-v0 \
        --variant budget_120k
"""

import argparse
import csv
import json
from pathlib import Path

import yaml

from agents.cli import positive
from controllers.threads import pin_single_thread

SEARCH_FILE = Path(__file__).resolve().parents[1] / "agents" / "configs" / "search.yml"


def variant_configs(algo: str, env_id: str, search_file: Path, base_file: Path) -> dict:
    """``{variant: config entry}``: the base entry with each variant's keys replaced."""
    variants = (yaml.safe_load(search_file.read_text()) or {}).get(env_id, {}).get(algo)
    if not variants:
        raise SystemExit(f"{search_file} has no variants for {algo} on {env_id}")
    base = yaml.safe_load(base_file.read_text())[env_id]
    return {name: {**base, **(overrides or {})} for name, overrides in variants.items()}


def _rows(run: Path, variant: str) -> list[dict]:
    with open(run / "evaluations.csv") as handle:
        return [{"variant": variant, **row} for row in csv.DictReader(handle)]


def recorded_rows(csv_path: Path) -> dict[tuple[str, int], list[dict]]:
    """The rows of an earlier search's CSV by (variant, seed); empty when there is none."""
    if not csv_path.exists():
        return {}
    recorded: dict[tuple[str, int], list[dict]] = {}
    with open(csv_path) as handle:
        for row in csv.DictReader(handle):
            recorded.setdefault((row["variant"], int(row["seed"])), []).append(row)
    return recorded


def summary_markdown(algo, env_id, rows, variants, seeds, base_config: str) -> str:
    """The body of the search's results page: one line per variant and training seed, each
    variant the entry of ``base_config`` (the path shown) with its keys replaced."""
    default = base_config == f"agents/configs/{algo}.yml"
    option = "" if default else f" --base-config {base_config}"
    lines = [
        f"Training seed(s) {seeds}, scored on the tuning seeds (agents.training.TUNING_SEEDS),",
        f"never on the evaluation seeds. Each variant is the entry of `{base_config}`",
        f"{'(the shipped configs) ' if default else ''}with the listed keys replaced; the "
        f"variants train with `python scripts/search.py --algo {algo} --env {env_id}{option}`",
        "(a run that exists resumes), and a run stopped before its budget shows fewer",
        "decisions. Wall times depend on what else shared the machine's cores.",
        "",
        "| variant | seed | changes from the base config | decisions | samples | wall min "
        "| final cost | best cost |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (variant, seed), group in rows.items():
        changes = json.dumps(variants[variant]) if variants[variant] else "(none)"
        final = group[-1]
        best = min(float(row["mean_cost"]) for row in group)
        lines.append(
            f"| {variant} | {seed} | `{changes}` | {int(final['timesteps']):,} | "
            f"{int(final.get('samples') or 0):,} | {float(final['wall_s']) / 60:.1f} | "
            f"{float(final['mean_cost']):.4g} | {best:.4g} |"
        )
    return "\n".join(lines)


def main(argv=None):
    from agents.training import ALGORITHMS, CONFIG_DIR, PROJECT_ROOT, TUNING_SEEDS

    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--algo", choices=ALGORITHMS, required=True, help="the algorithm searched")
    parser.add_argument("--env", required=True, help="environment id")
    parser.add_argument(
        "--seed", type=int, nargs="+", default=[100], help="training seed(s) (default: 100)"
    )
    parser.add_argument(
        "--timesteps", type=positive(int), help="decisions per variant (default: the config's)"
    )
    parser.add_argument(
        "--eval-freq", type=positive(int), default=10_000, help="decisions between evaluations"
    )
    parser.add_argument(
        "--tuning-episodes", type=positive(int), default=5, help="tuning seeds scored"
    )
    parser.add_argument(
        "--search-file", default=str(SEARCH_FILE), help="the variants (default: %(default)s)"
    )
    parser.add_argument(
        "--base-config", help="the algorithm's configs (default agents/configs/ALGO.yml)"
    )
    parser.add_argument("--runs", default="runs/search", help="parent of the runs")
    parser.add_argument(
        "--out", default=str(CONFIG_DIR / "search"), help="directory of the result pages"
    )
    parser.add_argument(
        "--workers", type=positive(int), default=2, help="parallel runs (local pool, <= 2)"
    )
    parser.add_argument(
        "--report-only", action="store_true", help="write the pages from the existing runs"
    )
    parser.add_argument(
        "--variant",
        nargs="+",
        help="train only these variants (default: all); the others are reported as they stand",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    _limit = pin_single_thread(torch_too=True)
    from agents.benchmark import TrainingJob, train_runs
    from agents.benchmark.pages import command_line, write_page

    variants_raw = yaml.safe_load(Path(args.search_file).read_text())[args.env][args.algo]
    base_config = Path(args.base_config or CONFIG_DIR / f"{args.algo}.yml")
    configs = variant_configs(args.algo, args.env, Path(args.search_file), base_config)
    unknown = sorted(set(args.variant or ()) - set(configs))
    if unknown:
        parser.error(f"--variant: {unknown} not among the variants {sorted(configs)}")
    slug = f"{args.algo}_{args.env.replace('/', '_')}"
    out = Path(args.out)
    recorded = recorded_rows(out / f"{slug}.csv")
    jobs, keys = [], []
    for name, entry in configs.items():
        run_parent = Path(args.runs) / slug / name
        run_parent.mkdir(parents=True, exist_ok=True)
        config_path = run_parent / "config.yml"
        config_path.write_text(yaml.safe_dump({args.env: entry}, sort_keys=False))
        for seed in args.seed:
            jobs.append(
                TrainingJob(
                    args.algo,
                    args.env,
                    seed,
                    str(run_parent / f"seed{seed}"),
                    args.timesteps,
                    str(config_path),
                    args.eval_freq,
                    TUNING_SEEDS[: args.tuning_episodes],
                )
            )
            keys.append((name, seed))
    to_train = {
        key
        for key in keys
        if not args.report_only and (args.variant is None or key[0] in args.variant)
    }
    from_runs = to_train | {
        key
        for key, job in zip(keys, jobs, strict=True)
        if (Path(job.out_dir) / "evaluations.csv").exists()
    }
    missing = [key for key in keys if key not in from_runs and key not in recorded]
    if missing:
        raise SystemExit(f"no evaluations for {missing}: neither a run nor a row of the CSV")
    trained = [job for key, job in zip(keys, jobs, strict=True) if key in to_train]
    train_runs(trained, backend="local", workers=args.workers, progress=not args.no_progress)
    rows = {
        key: _rows(Path(job.out_dir), key[0]) if key in from_runs else recorded[key]
        for key, job in zip(keys, jobs, strict=True)
    }
    out.mkdir(parents=True, exist_ok=True)
    with open(out / f"{slug}.csv", "w", newline="") as handle:
        fields = ["variant", "seed", "timesteps", "samples", "wall_s", "mean_cost", "std_cost"]
        writer = csv.DictWriter(handle, fields, extrasaction="ignore")
        writer.writeheader()
        for (_, seed), group in rows.items():
            writer.writerows({**row, "seed": seed} for row in group)
    shown = base_config.resolve()
    if shown.is_relative_to(PROJECT_ROOT):
        shown = shown.relative_to(PROJECT_ROOT)
    body = summary_markdown(args.algo, args.env, rows, variants_raw, args.seed, shown.as_posix())
    title = f"Hyperparameter search: {args.algo} on {args.env}"
    page = write_page(out / f"{slug}.md", title, body, command_line(__file__, argv))
    print(page.read_text())


if __name__ == "__main__":
    main()
