"""The receding-horizon policy on two of Gymnasium's classic-control tasks, scored as the RL zoo
scores its agents.

Runs ``controllers.classic_control``'s policy for ``--env`` over ``--episodes`` seeds from
``--seed-start`` with stable-baselines3's ``evaluate_policy`` (deterministic), prints the mean
return +/- std beside rl-baselines3-zoo's published scores for the same task, the decision
latency (median, p95), the share of decisions whose solve converged, the retries from the first
guess, the fallbacks and the clipped actions, and with ``--page`` writes them as a results page
(command, date, machine and versions first). ``--plot fig.png`` draws the first episodes'
trajectories (phase portrait) of each task, to fig_<task>.png.
"""

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from controllers.classic_control import BUILDERS
from controllers.threads import pin_single_thread

ZOO_SCORES = {
    "MountainCarContinuous-v0": {
        "a2c": (91.166, 0.255),
        "ars": (96.672, 0.784),
        "ddpg": (93.512, 0.048),
        "ppo": (88.343, 2.572),
        "sac": (94.679, 1.134),
        "td3": (93.483, 0.075),
        "tqc": (63.641, 45.259),
        "trpo": (92.489, 0.355),
    },
    "Pendulum-v1": {
        "a2c": (-162.965, 103.210),
        "ars": (-212.540, 160.444),
        "ddpg": (-152.099, 94.282),
        "ppo": (-172.225, 104.159),
        "sac": (-156.995, 88.714),
        "td3": (-151.855, 90.227),
        "trpo": (-174.631, 127.577),
    },
}
"""Mean and std of the episode return of rl-baselines3-zoo's trained agents (deterministic
policies), as published in its benchmark.md ("Performance of trained agents", the table of
``python -m utils.benchmark``; DLR-RM/rl-baselines3-zoo, commit 0088472b)."""


def report(env_id: str, figures: dict) -> str:
    """The text table of one run: ours, then the zoo's agents."""
    from controllers.evaluation import latency_summary

    returns = np.array(figures["returns"])
    latency = latency_summary(figures["latency_ms"])
    lines = [
        f"{env_id}: {len(returns)} episodes (seeds {figures['seeds']})",
        "",
        "| policy | mean return | std |",
        "|---|---:|---:|",
        f"| rhc (ours) | {returns.mean():.3f} | {returns.std():.3f} |",
    ]
    for algo, (mean, std) in sorted(ZOO_SCORES[env_id].items(), key=lambda kv: -kv[1][0]):
        lines.append(f"| {algo} (rl-zoo) | {mean:.3f} | {std:.3f} |")
    first = int(figures["seeds"].split("..")[0])
    worst = ", ".join(f"seed {first + k}: {returns[k]:.2f}" for k in np.argsort(returns)[:3])
    lines += [
        "",
        f"worst episodes: {worst}; episode length median "
        f"{np.median(figures['episode_lengths']):.0f}",
        f"decisions {figures['decisions']}: latency median {latency['median']:.2f} ms, "
        f"p95 {latency['p95']:.2f} ms, max {latency['max']:.1f} ms",
        f"converged {100 * figures['converged']:.2f} % (failures {figures['failures']}, "
        f"fallbacks {figures['fallbacks']}), retries from the first guess "
        f"{figures['retries']}, clipped actions {figures['clipped_actions']}",
    ]
    return "\n".join(lines)


def plot(env_id: str, trajectories: list, path: str, count: int = 4) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for k, observations in enumerate(trajectories[:count]):
        if env_id == "Pendulum-v1":
            x = np.arctan2(observations[:, 1], observations[:, 0])
            v = observations[:, 2]
        else:
            x, v = observations[:, 0], observations[:, 1]
        ax.plot(x, v, lw=0.8, label=f"episode {k + 1}")
    labels = {"Pendulum-v1": ("angle from upright [rad]", "rate [rad/s]")}
    xlabel, ylabel = labels.get(env_id, ("position", "velocity [per step]"))
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(f"{env_id}: receding-horizon policy, phase portrait")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def evaluate(env_id: str, episodes: int, seed_start: int = 0, progress=None) -> dict:
    """Mean return of the task's receding-horizon policy over the seeds seed_start,
    seed_start + 1, ... with ``stable_baselines3.common.evaluation.evaluate_policy``
    (deterministic, one episode per seed on a one-environment DummyVecEnv), and its solver's
    figures. ``progress(episode_return)`` is called after every episode.

    Returns a dict: ``returns`` (per seed), ``episode_lengths``, ``latency_ms`` (every
    decision), ``decisions``, ``converged`` (share of decisions whose solve converged, retries
    included), ``failures``, ``fallbacks``, ``retries``, ``clipped_actions``, and the
    ``trajectories`` (observations of every episode) for the plots.
    """
    import gymnasium as gym
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy

    policy = BUILDERS[env_id](gym.make(env_id))
    vec = make_vec_env(env_id, n_envs=1)
    returns, lengths, trajectories = [], [], []

    def record(local, _globals):
        trajectories[-1].append(np.array(local["observations"][0], dtype=float))

    for seed in range(seed_start, seed_start + episodes):
        vec.seed(seed)
        trajectories.append([])
        episode_returns, episode_lengths = evaluate_policy(
            policy, vec, n_eval_episodes=1, deterministic=True, return_episode_rewards=True,
            callback=record,
        )  # fmt: skip
        returns.append(float(episode_returns[0]))
        lengths.append(int(episode_lengths[0]))
        if progress is not None:
            progress(returns[-1])
    (log,) = policy.logs
    return {
        "returns": returns,
        "episode_lengths": lengths,
        "latency_ms": 1e3 * np.array(log.latency),
        "decisions": len(log.status),
        "converged": 1.0 - log.failures / len(log.status),
        "failures": log.failures,
        "fallbacks": log.fallbacks,
        "retries": log.retries,
        "clipped_actions": log.clipped_actions,
        "trajectories": [np.array(t) for t in trajectories],
    }


def main(argv=None):
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--env",
        nargs="+",
        choices=sorted(BUILDERS),
        default=list(BUILDERS),
        help="task ids (default both)",
    )
    parser.add_argument("--episodes", type=int, default=100, help="episodes (one per seed)")
    parser.add_argument("--seed-start", type=int, default=0, help="first seed")
    parser.add_argument("--page", help="write a results page here (e.g. docs/results/...md)")
    parser.add_argument("--plot", help="save a phase portrait of the first episodes here")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    _threads = pin_single_thread()  # noqa: F841  (the limit holds while referenced)

    from tqdm import tqdm

    texts, pictures = [], []
    for env_id in args.env:
        with tqdm(
            total=args.episodes, desc=env_id, disable=args.no_progress, file=sys.stderr
        ) as bar:

            def progress(episode_return):
                bar.update(1)
                bar.set_postfix(last=f"{episode_return:.2f}")

            figures = evaluate(env_id, args.episodes, args.seed_start, progress)
        figures["seeds"] = f"{args.seed_start}..{args.seed_start + args.episodes - 1}"
        texts.append(report(env_id, figures))
        print(texts[-1] + "\n", flush=True)
        if args.plot:
            path = Path(args.plot)
            pictures.append(
                path.with_name(f"{path.stem}_{env_id.split('-')[0].lower()}{path.suffix}")
            )
            plot(env_id, figures["trajectories"], pictures[-1])
    if args.page:
        from agents.benchmark.pages import command_line, write_page

        body = "\n\n".join(f"```text\n{text}\n```" for text in texts)
        body += "".join(
            f"\n\n![phase portrait]({os.path.relpath(picture, Path(args.page).parent)})"
            for picture in pictures
        )
        write_page(
            args.page,
            "Classic control: the receding-horizon policy against the RL zoo",
            body,
            command_line(__file__, argv),
        )


if __name__ == "__main__":
    main()
