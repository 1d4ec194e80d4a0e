"""Train a stable-baselines3 agent on one of the project's environments.

Hyperparameters, environment arguments and wrappers come from agents/configs/<algo>.yml (keyed by
environment id). Evaluates on the fixed evaluation seeds every --eval-freq steps, checkpoints
atomically, logs to TensorBoard (<out>/tb), and resumes from <out> when run again.

    python scripts/train.py --algo ppo --env tether_env/RigidTetherRetrieval-v0 --seed 0
"""

import argparse

from controllers.threads import pin_single_thread


def main(argv=None):
    from agents.training import ALGORITHMS, EVAL_SEEDS

    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--algo", choices=ALGORITHMS, required=True)
    parser.add_argument(
        "--env", required=True, help="environment id, e.g. tether_env/RigidTetherRetrieval-v0"
    )
    parser.add_argument("--seed", type=int, default=0, help="training seed (default: 0)")
    parser.add_argument("--timesteps", type=int, help="total steps (default: the config's)")
    parser.add_argument("--config", help="hyperparameter YAML (default: agents/configs/ALGO.yml)")
    parser.add_argument("--out", help="run directory (default: runs/ALGO/ENV/seedSEED)")
    parser.add_argument("--eval-freq", type=int, default=20_000, help="steps between evaluations")
    parser.add_argument(
        "--eval-episodes",
        type=int,
        default=5,
        help="evaluation seeds used (the first K of agents.training.EVAL_SEEDS)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    if not 1 <= args.eval_episodes <= len(EVAL_SEEDS):
        parser.error(f"--eval-episodes must be in 1..{len(EVAL_SEEDS)}")
    _limit = pin_single_thread(torch_too=True)
    from agents.training import train

    out = args.out or f"runs/{args.algo}/{args.env.replace('/', '_')}/seed{args.seed}"
    path = train(
        args.algo,
        args.env,
        seed=args.seed,
        out_dir=out,
        timesteps=args.timesteps,
        config_path=args.config,
        eval_freq=args.eval_freq,
        eval_seeds=EVAL_SEEDS[: args.eval_episodes],
        progress_bar=not args.no_progress,
    )
    print(f"trained agent written to {path}")


if __name__ == "__main__":
    main()
