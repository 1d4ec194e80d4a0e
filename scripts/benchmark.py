"""Head-to-head benchmark: receding horizon, filter in the loop, baselines and RL agents.

Every policy plays the same episodes (environment, scenario, evaluation seed: common random
numbers). Writes to ``--out`` (default results/): benchmark.md (the tables), benchmark.csv (one
row per env, scenario and policy), episodes.csv (one row per episode), benchmark.json (the
summary), benchmark_config.json (what was run, wall time) and the plots benchmark_cost.png,
benchmark_trajectories.png and benchmark_learning_curves.png (when the RL runs have
evaluations.csv). ``--json`` also prints the JSON. RL agents are the runs under ``--agents``
(default agents/pretrained/<algo>/<env>/seed<k>).

``--quick`` is the ``make demo`` configuration: both tether environments, both scenarios,
2 evaluation seeds, every available policy (pretrained agents). The F-15
(``--envs tether_env/F15Fault-v0``: scenarios ``locked`` and ``hard_over``) is not in it: one
30 s episode behind the SR-UKF takes 15-25 s of wall time, which would take ``make demo`` past
its 5 minutes.
"""

import argparse
import json
import sys
import time
from collections import defaultdict
from pathlib import Path

QUICK = {
    "envs": ["tether_env/RigidTetherRetrieval-v0", "tether_env/FlexibleTetherRetrieval-v0"],
    "scenarios": None,  # every scenario of each environment
    "seeds": 2,
}


def _policy_specs(env_id, kinds, agents_root, bench):
    """The specs of ``kinds`` on ``env_id``; RL runs found under ``agents_root``."""
    agents = bench.discover_agents(env_id, agents_root)
    specs = []
    for kind in kinds:
        if kind in ("rhc", "baseline"):
            specs.append(bench.PolicySpec(kind, kind))
        elif kind == "rhc+filter":
            specs.append(bench.with_filter(bench.PolicySpec("rhc", "rhc")))
        elif kind == "rl":
            specs += [spec for spec in agents if spec.kind == "rl"]
        elif kind == "rl+filter":  # agents trained on the true state, and on estimates
            specs += [bench.with_filter(spec) for spec in agents if spec.kind == "rl"]
            specs += [spec for spec in agents if spec.kind == "rl+filter"]
    return specs


def _reference_costs_on_training_seeds(rl_specs, policies, bench, **backend_options):
    """Mean cost of the receding-horizon controller and of the baseline law on the episodes
    each algorithm's runs were evaluated on while training (their metadata's ``eval_seeds`` on
    their training ``env_kwargs``: the tether's perturbed starts, the F-15's training faults),
    keyed by (env id, algorithm), so that the learning curves and the horizontal lines compare
    the same episodes."""
    episodes = defaultdict(set)  # (env id, training kwargs as JSON) -> evaluation seeds
    trained_on = {}  # (env id, algorithm) -> training kwargs as JSON
    for spec in rl_specs:
        metadata = json.loads((Path(spec.path) / "metadata.json").read_text())
        # Each kind picks its own observation (the state, or the measurements behind the
        # filter): only the training episode's start and faults are kept.
        kwargs = {k: v for k, v in metadata["config"]["env_kwargs"].items() if k != "observation"}
        key = (metadata["env_id"], json.dumps(kwargs, sort_keys=True))
        episodes[key].update(metadata["eval_seeds"])
        trained_on[metadata["env_id"], spec.algo] = key
    costs = defaultdict(dict)
    for env, kwargs in episodes:
        scenario = bench.Scenario("training", json.loads(kwargs))
        for kind in ("rhc", "baseline"):
            specs = [spec for spec in policies.get(env, []) if spec.kind == kind]
            if specs:
                tasks = bench.episode_tasks(
                    [env], [scenario], {env: specs[:1]}, sorted(episodes[env, kwargs]), oracle=False
                )
                results = bench.run_tasks(tasks, progress=False, **backend_options)
                costs[env, kwargs][kind] = sum(r["record"]["cost"] for r in results) / len(results)
    return {pair: costs[key] for pair, key in trained_on.items()}


def main(argv=None):
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--envs", nargs="+", default=QUICK["envs"], help="environment ids")
    parser.add_argument(
        "--scenarios",
        nargs="+",
        default=QUICK["scenarios"],
        help="scenario names (default: every scenario of each environment)",
    )
    parser.add_argument(
        "--seeds", type=int, default=5, help="number of evaluation seeds (default: %(default)s)"
    )
    parser.add_argument(
        "--policies",
        nargs="+",
        default=None,
        help="policy kinds: rhc rhc+filter baseline rl rl+filter (default: all available)",
    )
    parser.add_argument("--agents", default=None, help="root of the RL run directories")
    parser.add_argument("--backend", choices=("local", "ray"), default="local")
    parser.add_argument("--address", default=None, help="address of an existing Ray cluster")
    parser.add_argument("--workers", type=int, default=2, help="parallel episodes (local: <= 2)")
    parser.add_argument("--out", default="results", help="output directory")
    parser.add_argument("--json", action="store_true", help="print the JSON summary")
    parser.add_argument(
        "--episode-time",
        type=float,
        default=None,
        help="override the episode time, in the environment's unit (tether: its time unit, "
        "1/orbit rate; F-15: s, the fault starting in [8, 12] s)",
    )
    parser.add_argument("--no-oracle", action="store_true", help="skip the oracle solves")
    parser.add_argument("--no-plots", action="store_true")
    parser.add_argument("--quick", action="store_true", help="the make demo configuration")
    parser.add_argument(
        "--page",
        type=Path,
        default=None,
        help="also write the tables as a results page with its provenance (command, date, "
        "machine, versions), e.g. docs/results/benchmark.md",
    )
    parser.add_argument(
        "--readme",
        type=Path,
        default=None,
        help="rewrite the headline table of this README (between its headline markers) with "
        "this run's environments",
    )
    args = parser.parse_args(argv)
    if args.quick:
        args.envs, args.scenarios, args.seeds = QUICK["envs"], QUICK["scenarios"], QUICK["seeds"]

    from controllers.threads import pin_single_thread

    _limit = pin_single_thread()
    import agents.benchmark as bench
    from agents.training import EVAL_SEEDS

    if args.backend == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            sys.exit(bench.RAY_INSTALL_HINT)
    if not 1 <= args.seeds <= len(EVAL_SEEDS):
        sys.exit(f"--seeds must be in 1..{len(EVAL_SEEDS)} (the published evaluation seeds)")
    available = [k for k in bench.KINDS if k not in bench.FILTER_KINDS or bench.filter_available()]
    kinds = args.policies or available
    unknown = sorted(set(kinds) - set(bench.KINDS))
    if unknown:
        sys.exit(f"unknown policy kinds {unknown}; choose from {bench.KINDS}")
    missing = [k for k in kinds if k not in available]
    if missing:
        sys.exit(f"{missing} unavailable: controllers.in_the_loop does not import")
    agents_root = args.agents or bench.PRETRAINED_DIR
    policies = {env: _policy_specs(env, kinds, agents_root, bench) for env in args.envs}
    for env in args.envs:
        if ("rl" in kinds or "rl+filter" in kinds) and not bench.discover_agents(env, agents_root):
            print(f"note: no RL agents for {env} under {agents_root}", file=sys.stderr)
    known = {env: bench.scenarios(env) for env in args.envs}
    unknown = sorted(set(args.scenarios or ()) - {name for s in known.values() for name in s})
    if unknown:
        known_names = {env: sorted(names) for env, names in known.items()}
        sys.exit(f"unknown scenarios {unknown}; known: {known_names}")
    tasks, episode_kwargs = [], {}
    for env in args.envs:
        # Each environment runs the requested scenarios it has (all by default).
        names = [name for name in args.scenarios or known[env] if name in known[env]]
        env_kwargs = {}
        if args.episode_time is not None:
            env_kwargs = {"episode_time": args.episode_time}
        episode_kwargs[env] = env_kwargs
        tasks += bench.episode_tasks(
            [env],
            names,
            policies,
            EVAL_SEEDS[: args.seeds],
            env_kwargs=env_kwargs,
            oracle=not args.no_oracle,
        )
    started = time.perf_counter()
    results = bench.run_tasks(
        tasks, backend=args.backend, workers=args.workers, address=args.address
    )
    wall = time.perf_counter() - started
    summary = bench.summarise(results)
    config = {
        "envs": args.envs,
        "scenarios": sorted({task.scenario.name for task in tasks}),
        "seeds": list(EVAL_SEEDS[: args.seeds]),
        "policies": kinds,
        "backend": args.backend,
        "episode_kwargs": episode_kwargs,
        "episodes": len(tasks),
        "wall_s": wall,
    }

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    table = bench.markdown_table(summary)
    (out / "benchmark.md").write_text(table)
    bench.write_csv(bench.summary_rows(summary), out / "benchmark.csv")
    bench.write_csv([r["record"] for r in results], out / "episodes.csv")
    (out / "benchmark.json").write_text(bench.to_json(summary))
    (out / "benchmark_config.json").write_text(bench.to_json(config))
    if not args.no_plots:
        bench.plot_costs(summary, out / "benchmark_cost.png")
        bench.plot_trajectories(results, out / "benchmark_trajectories.png")
        rl_specs = [s for specs in policies.values() for s in specs if s.kind == "rl"]
        reference = {}
        if args.episode_time is None:  # a shortened episode is not what training evaluated
            reference = _reference_costs_on_training_seeds(
                rl_specs,
                policies,
                bench,
                backend=args.backend,
                workers=args.workers,
                address=args.address,
            )
        bench.plot_learning_curves(
            rl_specs,
            reference,
            out / "benchmark_learning_curves.png",
        )
    if args.page is not None:
        from agents.benchmark.pages import command_line, write_page

        note = (
            f"{len(tasks)} episodes, {wall:.0f} s of wall time; plots and CSV in `{out}/`.\n\n"
            "Cost = −return (the paper's objective J on the tether), mean over evaluation seeds "
            "with a bootstrap 95 % interval; RL: interquartile mean over training seeds."
        )
        write_page(
            args.page, "Head-to-head benchmark", f"{note}\n\n{table}", command_line(__file__, argv)
        )
    if args.readme is not None:
        from agents.benchmark.pages import HEADLINE_END, HEADLINE_START, replace_block

        text = args.readme.read_text()
        previous = text.split(HEADLINE_START)[-1].split(HEADLINE_END)[0]
        args.readme.write_text(replace_block(text, bench.headline_table(summary, previous)))
    if args.json:
        print(bench.to_json(summary))
    else:
        print(table)
        print(f"{len(tasks)} episodes in {wall:.1f} s; written to {out}/")


if __name__ == "__main__":
    main()
