"""Train stable-baselines3 agents on one of the project's environments.

Hyperparameters, environment arguments and wrappers come from agents/configs/<algo>.yml (keyed by
environment id). Evaluates on the fixed evaluation seeds every --eval-freq steps, checkpoints
atomically, logs to TensorBoard (<out>/tb), and resumes from <out> when run again. Several
training seeds run as parallel tasks: a local process pool (default) or Ray. ``--filter`` trains
on the square-root UKF's estimates instead of the true state (the measurement-observation env
behind agents.wrappers.FilteredObservation; configs in agents/configs/filter/).

    python scripts/train.py --algo ppo --env tether_env/RigidTetherRetrieval-v0 --seed 0
    python scripts/train.py --algo ppo --env tether_env/RigidTetherRetrieval-v0 --seed 0 1 2 \\
        --backend ray
    python scripts/train.py --algo ppo --env tether_env/RigidTetherRetrieval-v0 --filter
    python scripts/train.py --algo ppo sac td3 --env tether_env/RigidTetherRetrieval-v0 \\
        tether_env/F15Fault-v0 --seed 0 1 2 3 4 --out agents/pretrained

With several algorithms or environments every (algorithm, environment, seed) is one task of the
pool, and --out is the root of ``[filter/]ALGO/ENV/seed<k>``.
"""

import argparse

from agents.cli import positive
from controllers.threads import pin_single_thread


def main(argv=None):
    from agents.training import ALGORITHMS, CONFIG_DIR, EVAL_SEEDS

    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--algo", choices=ALGORITHMS, nargs="+", required=True)
    parser.add_argument(
        "--env",
        nargs="+",
        required=True,
        help="environment id(s), e.g. tether_env/RigidTetherRetrieval-v0",
    )
    parser.add_argument(
        "--seed", type=int, nargs="+", default=[0], help="training seed(s) (default: 0)"
    )
    parser.add_argument(
        "--timesteps", type=positive(int), help="total steps (default: the config's)"
    )
    parser.add_argument(
        "--config",
        help="hyperparameter YAML (default: agents/configs/ALGO.yml, with --filter "
        "agents/configs/filter/ALGO.yml)",
    )
    parser.add_argument(
        "--filter",
        action="store_true",
        help="train on the square-root UKF's estimates from the measurement env",
    )
    parser.add_argument(
        "--out",
        help="run directory, or with several seeds the parent of seed<k>/ "
        "(default: runs/ALGO/ENV/seed<k>, with --filter runs/filter/ALGO/ENV/seed<k>)",
    )
    parser.add_argument(
        "--eval-freq", type=positive(int), default=20_000, help="steps between evaluations"
    )
    parser.add_argument(
        "--eval-episodes",
        type=positive(int),
        default=5,
        help="evaluation seeds used (the first K of agents.training.EVAL_SEEDS)",
    )
    parser.add_argument(
        "--backend", choices=("local", "ray"), default="local", help="for several seeds"
    )
    parser.add_argument("--address", help="address of an existing Ray cluster")
    parser.add_argument(
        "--workers", type=positive(int), default=2, help="parallel seeds (local: <= 2)"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    if not 1 <= args.eval_episodes <= len(EVAL_SEEDS):
        parser.error(f"--eval-episodes must be in 1..{len(EVAL_SEEDS)}")
    _limit = pin_single_thread(torch_too=True)
    from agents.benchmark import TrainingJob, run_training_job, train_runs

    pairs = [(algo, env) for env in args.env for algo in args.algo]
    several = len(pairs) > 1
    if several and args.config is not None:
        parser.error("--config names one algorithm's file: give one --algo and one --env")

    def config_path(algo):
        if args.config is None and args.filter:
            return str(CONFIG_DIR / "filter" / f"{algo}.yml")
        return args.config

    def out_dir(algo, env, seed):
        variant = "filter/" if args.filter else ""
        run = f"{variant}{algo}/{env.replace('/', '_')}/seed{seed}"
        if args.out is None:
            return f"runs/{run}"
        if several:
            return f"{args.out}/{run}"
        return args.out if len(args.seed) == 1 else f"{args.out}/seed{seed}"

    single = not several and len(args.seed) == 1 and args.backend == "local"
    jobs = [
        TrainingJob(
            algo,
            env,
            seed,
            out_dir(algo, env, seed),
            args.timesteps,
            config_path(algo),
            args.eval_freq,
            EVAL_SEEDS[: args.eval_episodes],
            progress_bar=single and not args.no_progress,
        )
        for algo, env in pairs
        for seed in args.seed
    ]
    if single:  # in this process, with SB3's own progress bar
        paths = [run_training_job(jobs[0])]
    else:
        paths = train_runs(
            jobs,
            backend=args.backend,
            workers=args.workers,
            address=args.address,
            progress=not args.no_progress,
        )
    for path in paths:
        print(f"trained agent written to {path}")


if __name__ == "__main__":
    main()
