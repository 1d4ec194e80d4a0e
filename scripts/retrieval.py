"""Reproduce Williams' Fig. 2: receding-horizon retrieval of a subsatellite on a tether.

Runs the paper's controller (N = 30, alpha = beta = 0.94, T = 2, sample 0.01, Q = I, R = 1,
S_f = diag(1, 1, 10, 1), u_d = 0.15; rigid-rod prior model) from (0, 0, 1, 0) towards
(0, 0, 0.05, 0) for two orbits, on the flexible lumped-mass tether (the paper's truth) and on
the rigid model itself, and prints: time to Lambda < 0.1 and < 0.06 (orbits), final Lambda and
theta, max |theta|, tension range (nondimensional and newtons), total cost J, and solver
statistics (latency median / p95 / max, iterations, failures, fallbacks).

The controller plans within the reel's tensions 0 <= u <= u_max; each plant is also flown with
the paper's unbounded plan (``--no-paper-variant`` skips it), and the largest difference of the
two tension histories is printed: on this retrieval the applied tension never reaches the
bounds (only some plans do, late in their horizon), so both reproduce Fig. 2 as published (J
equal to a few parts in a million). ``--compare`` adds a sweep of
method (Newton, QL) and Jacobi alpha = beta (-0.5, 0, 0.94).
"""

import argparse
import json
import math
import os
import time
from pathlib import Path

import numpy as np

from controllers.evaluation import latency_summary
from controllers.tether import tether_rhc
from controllers.threads import pin_single_thread
from tether_env.envs.episode_end import ended_in_loss

PLANTS = {
    "flexible": "tether_env/FlexibleTetherRetrieval-v0",
    "rigid": "tether_env/RigidTetherRetrieval-v0",
}


def first_crossing_orbits(times, lengths, level):
    below = np.flatnonzero(lengths < level)
    return None if below.size == 0 else float(times[below[0]] / (2.0 * math.pi))


def run(plant, method="newton", degree=30, alpha=0.94, delay=0.0, seed=0, tension_bounds=True):
    """One closed-loop retrieval; returns (metrics dict, episode)."""
    import gymnasium as gym

    import tether_env  # noqa: F401  (registers the environments)
    from controllers.evaluation import rollout

    env = gym.make(PLANTS[plant])
    task = env.unwrapped
    policy = tether_rhc(
        env,
        method=method,
        degree=degree,
        alpha=alpha,
        delay=delay,
        time_unit_seconds=1.0 / task.parameters.orbit_rate,
        tension_bounds=tension_bounds,
    )
    start = time.perf_counter()
    episode = rollout(env, policy, seed=seed)
    wall = time.perf_counter() - start
    env.close()
    states = episode.info_array("state")
    times = episode.info_array("time")
    tension = episode.info_array("tension")[1:]  # the tension applied over each step
    log = policy.logs[0]
    latency_ms = 1e3 * np.array(log.latency)
    metrics = {
        "plant": plant,
        "method": method,
        "degree": degree,
        "alpha": alpha,
        "delay": delay,
        "tension_bounds": tension_bounds,
        "orbits_to_0_1": first_crossing_orbits(times, states[:, 2], 0.1),
        "orbits_to_0_06": first_crossing_orbits(times, states[:, 2], 0.06),
        "final_lambda": float(states[-1, 2]),
        "final_theta_deg": float(np.degrees(states[-1, 0])),
        "max_abs_theta_deg": float(np.degrees(np.abs(states[:, 0]).max())),
        "min_tension": float(tension.min()),
        "max_tension": float(tension.max()),
        "min_tension_N": float(task.parameters.tension_to_newtons(tension.min())),
        "max_tension_N": float(task.parameters.tension_to_newtons(tension.max())),
        "cost": -episode.episode_return,
        "lost": ended_in_loss(episode.infos[-1]),
        "termination_reason": episode.infos[-1]["termination_reason"],
        "latency_ms": latency_summary(latency_ms),
        "iterations_mean": float(np.mean(log.iterations)),
        "decisions": len(log.latency),
        "failures": log.failures,
        "fallbacks": log.fallbacks,
        "wall_s": wall,
    }
    return metrics, episode


def format_run(m):
    def orbits(v):
        return "never" if v is None else f"{v:.3f} orbits"

    lat = m["latency_ms"]
    return "\n".join(
        [
            f"[{m['plant']}] {m['method']}, N = {m['degree']}, alpha = beta = {m['alpha']}, "
            f"delay = {m['delay']}, "
            + ("plan within 0 <= u <= u_max" if m["tension_bounds"] else "paper's unbounded plan"),
            f"  Lambda < 0.1: {orbits(m['orbits_to_0_1'])}   Lambda < 0.06: "
            f"{orbits(m['orbits_to_0_06'])}",
            f"  final Lambda {m['final_lambda']:.4f}, final theta {m['final_theta_deg']:+.2f} deg, "
            f"max |theta| {m['max_abs_theta_deg']:.2f} deg",
            f"  tension {m['min_tension']:.3f} .. {m['max_tension']:.3f} "
            f"({m['min_tension_N']:.1f} .. {m['max_tension_N']:.1f} N)   cost J = {m['cost']:.5f}"
            + (f"   TETHER LOST: {m['termination_reason']}" if m["lost"] else ""),
            f"  solver: latency median {lat['median']:.3f} ms, p95 {lat['p95']:.3f} ms, max "
            f"{lat['max']:.3f} ms; {m['iterations_mean']:.2f} iterations/decision over "
            f"{m['decisions']} decisions; {m['failures']} failures, {m['fallbacks']} fallbacks; "
            f"wall {m['wall_s']:.2f} s",
        ]
        + (
            [f"  largest tension difference from the bounded plan: {difference:.3g}"]
            if (difference := m.get("max_tension_difference")) is not None
            else []
        )
    )


def plot(episodes, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    styles = {"flexible": dict(color="C0", lw=1.6), "rigid": dict(color="C1", lw=1.2, ls="--")}
    for plant, episode in episodes.items():
        orbits = episode.info_array("time") / (2.0 * math.pi)
        states = episode.info_array("state")
        tension = episode.info_array("tension")[1:]
        axes[0].plot(orbits, states[:, 2], label=plant, **styles[plant])
        axes[1].plot(orbits, np.degrees(states[:, 0]), **styles[plant])
        axes[2].step(orbits[:-1], tension, where="post", **styles[plant])
    axes[0].set_ylabel("a) length  $\\Lambda$")
    axes[1].set_ylabel("b) libration  $\\theta$ [deg]")
    axes[2].set_ylabel("c) tension  $u$")
    axes[2].set_xlabel("orbits")
    axes[0].legend()
    for axis in axes:
        axis.grid(alpha=0.3)
    fig.suptitle("Receding-horizon retrieval (Williams, Fig. 2): rigid-rod prior model")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--json", action="store_true", help="print the runs as JSON")
    parser.add_argument("--plot", metavar="FILE", help="write Fig. 2 (PNG) to FILE")
    parser.add_argument(
        "--method",
        choices=("newton", "ql"),
        default="newton",
        help="solver iteration (default: %(default)s; ql is the paper's)",
    )
    parser.add_argument("--degree", type=int, default=30, help="N (default: %(default)s)")
    parser.add_argument(
        "--alpha",
        type=float,
        default=0.94,
        help="Jacobi alpha = beta (default: %(default)s, the paper's)",
    )
    parser.add_argument(
        "--delay",
        default="0",
        help="computation delay: nondimensional time, or 'measured' for the "
        "solver's wall latency (default: 0, as in the paper)",
    )
    parser.add_argument(
        "--plants",
        nargs="+",
        choices=sorted(PLANTS),
        default=["flexible", "rigid"],
        help="plants to run",
    )
    parser.add_argument(
        "--no-paper-variant",
        dest="paper_variant",
        action="store_false",
        help="do not also fly each plant with the paper's unbounded plan",
    )
    parser.add_argument(
        "--compare", action="store_true", help="also sweep method x alpha on the rigid plant"
    )
    parser.add_argument(
        "--page",
        type=Path,
        default=None,
        help="also write the runs as a results page with its provenance, e.g. "
        "docs/results/retrieval.md",
    )
    args = parser.parse_args(argv)
    delay = args.delay if args.delay == "measured" else float(args.delay)
    _limit = pin_single_thread()

    runs, episodes = [], {}
    settings = dict(method=args.method, degree=args.degree, alpha=args.alpha, delay=delay)
    for plant in args.plants:
        metrics, episodes[plant] = run(plant, **settings)
        runs.append(metrics)
        if args.paper_variant:
            paper, paper_episode = run(plant, **settings, tension_bounds=False)
            paper["max_tension_difference"] = float(
                np.abs(
                    episodes[plant].info_array("tension")[1:]
                    - paper_episode.info_array("tension")[1:]
                ).max()
            )
            runs.append(paper)
    if args.compare:
        for method in ("newton", "ql"):
            for alpha in (-0.5, 0.0, 0.94):
                if (method, alpha) != (args.method, args.alpha) or "rigid" not in args.plants:
                    runs.append(
                        run("rigid", method=method, degree=args.degree, alpha=alpha, delay=delay)[0]
                    )
    if args.plot:
        plot(episodes, args.plot)
    if args.json:
        print(json.dumps({"runs": runs}, indent=2))
    else:
        print("\n\n".join(format_run(m) for m in runs))
        if args.plot:
            print(f"\nFig. 2 written to {args.plot}")
    if args.page is not None:
        from agents.benchmark.pages import command_line, write_page

        report = "\n\n".join(format_run(m) for m in runs)
        figure = ""
        if args.plot:
            figure = f"![Fig. 2]({os.path.relpath(args.plot, args.page.parent)})\n\n"
        write_page(
            args.page,
            "Receding-horizon retrieval (Fig. 2)",
            f"{figure}```text\n{report}\n```",
            command_line(__file__, argv),
        )


if __name__ == "__main__":
    main()
