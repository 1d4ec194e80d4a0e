"""Filter-in-the-loop control of the F-15 through a stabilator fault: three controllers.

On ``tether_env/F15Fault-v0`` (hold attitude and altitude; full sensors at 50 Hz), over the
same seeds:

1. ``lqr``: the fault-unaware LQR designed at trim, fed by the SR-UKF's state estimate.
2. ``adaptive_rhc``: receding-horizon control with the pseudospectral solver (Newton) on the
   linear model with the SR-UKF's current fault estimate (horizon 1 s, N = 10, 50 Hz).
3. ``oracle_rhc``: the same controller fed the true state and the true fault.

(:mod:`controllers.f15.control`). Faults: ``locked`` (the left stabilator freezes where it is,
the environment's default fault) and ``hard_over`` (it runs to +5°), at a time drawn uniformly
in [8, 12] s. Reports per controller: the environment's tracking cost per step before and after
the onset, the loss-of-control rate, the control effort (mean |a − a_trim|² per step), the
recovery time (from onset until |roll| < 2°, |pitch error| < 1° and |altitude error| < 50 ft
hold to the end; :mod:`controllers.f15.metrics`, shared with the head-to-head benchmark), and
the latency of each decision (filter + controller) with the misses of the 20 ms deadline, plus
the solver's own latency and its failures.
"""

import argparse
import io
import json
import sys
from pathlib import Path

import numpy as np

from agents.cli import positive
from controllers.evaluation import TimedPolicy, latency_summary
from controllers.f15 import episode_metrics, fault_onset
from controllers.threads import pin_single_thread
from tether_env.physics.f15 import euler_from_quaternion
from tether_env.scenarios import F15_EPISODE_TIME_S as EPISODE_TIME_S
from tether_env.scenarios import F15_FAULTS as FAULTS
from tether_env.scenarios import F15_ONSET_S as ONSET_S
from tether_env.scenarios import f15_scenario

DEADLINE_S = 0.02
CONTROLLERS = ("lqr", "adaptive_rhc", "oracle_rhc")


KINDS = {"lqr": "baseline", "adaptive_rhc": "rhc+filter", "oracle_rhc": "rhc"}
"""Each controller is the head-to-head benchmark's policy of this kind on the F-15."""


def make_controller(name, env_kwargs):
    """(policy, environment to run it on, FaultAdaptiveRHC or None, filter wrapper or None),
    built by the benchmark's F-15 family."""
    import agents.benchmark as bench
    from controllers.in_the_loop import FilterInTheLoop

    kind = KINDS[name]
    family = bench.family_of(bench.F15_ID)
    env = family.make_env(bench.F15_ID, env_kwargs, kind in family.filter_kinds)
    policy = bench.build_policy(bench.PolicySpec(name, kind), env)
    looped = policy if isinstance(policy, FilterInTheLoop) else None
    inner = policy if looped is None else looped.policy
    return policy, env, (None if kind == "baseline" else inner), looped


def _stats(values):
    values = [v for v in values if v is not None]
    if not values:
        return None
    return {"mean": float(np.mean(values)), "std": float(np.std(values)), "n": len(values)}


def _latency(seconds):
    ms = 1e3 * np.asarray(seconds)
    return {
        **latency_summary(ms),
        "deadline_misses": int(np.sum(ms > 1e3 * DEADLINE_S)),
        "decisions": int(ms.size),
    }


def run_controller(name, fault, seeds, episode_time, onset=ONSET_S):
    from controllers.evaluation import rollout

    scenario = f15_scenario(fault, episode_time, onset)
    policy, env, rhc, looped = make_controller(name, scenario.env_kwargs)
    timed = TimedPolicy(policy)
    per_seed, traces = [], []
    for seed in seeds:
        episode = rollout(env, timed, seed=seed)
        onset = fault_onset(episode)
        per_seed.append(episode_metrics(episode, env, onset))
        traces.append((episode.info_array("time"), episode.info_array("state"), onset))
    out = {
        "cost_pre_fault": _stats([m["cost_pre_fault"] for m in per_seed]),
        "cost_post_fault": _stats([m["cost_post_fault"] for m in per_seed]),
        "loss_of_control_rate": float(np.mean([m["lost"] for m in per_seed])),
        "control_effort": _stats([m["effort"] for m in per_seed]),
        "recovery_s": _stats([m["recovery_s"] for m in per_seed]),
        "not_recovered": int(sum(m["recovery_s"] is None for m in per_seed)),
        "decision_latency_ms": _latency(timed.latency),
        "per_seed": per_seed,
    }
    if rhc is not None:
        latency = np.concatenate([log.latency for log in rhc.rhc.logs])
        out["solver_latency_ms"] = _latency(latency)
        out["solver_failures"] = int(sum(log.failures for log in rhc.rhc.logs))
        out["solver_fallbacks"] = int(sum(log.fallbacks for log in rhc.rhc.logs))
        out["model_rebuilds"] = rhc.rebuilds
    if looped is not None:
        out["filter_fallbacks"] = looped.stats.fallbacks
    return out, traces


def print_table(fault, results, file=sys.stdout):
    print(f"\nFault: {fault} left stabilator", file=file)
    print(
        f"{'controller':13} {'cost pre':>9} {'cost post':>10} {'lost':>5} {'effort':>8} "
        f"{'recov s':>8} {'lat med':>8} {'lat p95':>8} {'lat max':>8} {'miss':>5} {'fail':>5}",
        file=file,
    )
    for name, r in results.items():
        lat = r["decision_latency_ms"]

        def mean(key, r=r):
            return "-" if r[key] is None else f"{r[key]['mean']:.3g}"

        print(
            f"{name:13} {mean('cost_pre_fault'):>9} {mean('cost_post_fault'):>10} "
            f"{r['loss_of_control_rate']:5.2f} {mean('control_effort'):>8} "
            f"{mean('recovery_s'):>8} {lat['median']:8.2f} {lat['p95']:8.2f} {lat['max']:8.2f} "
            f"{lat['deadline_misses']:5d} {r.get('solver_failures', 0):5d}",
            file=file,
        )
    print(
        "cost: the environment's tracking cost per step (mean over seeds); lat: ms per decision "
        "(filter + controller); miss: decisions over 20 ms; fail: solver failures.",
        file=file,
    )


def plot(traces, directory):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    for fault, by_controller in traces.items():
        fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
        for name, runs in by_controller.items():
            t, states, onset = runs[0]
            roll, pitch, _ = euler_from_quaternion(states[:, 6:10])
            axes[0].plot(t, np.degrees(roll), label=name)
            axes[1].plot(t, np.degrees(pitch))
            axes[2].plot(t, states[:, 2] - states[0, 2])
        for ax, label in zip(
            axes, ("roll (deg)", "pitch (deg)", "altitude change (ft)"), strict=True
        ):
            ax.axvline(onset, color="k", ls=":")
            ax.set_ylabel(label)
        axes[0].legend(fontsize=8)
        axes[-1].set_xlabel("time (s)")
        fig.suptitle(f"{fault} left stabilator, first seed")
        fig.tight_layout()
        fig.savefig(out / f"f15_control_{fault}.png", dpi=90)
        plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seeds", type=positive(int), default=10, help="episodes per controller")
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument(
        "--episode-time", type=positive(float), default=EPISODE_TIME_S, help="s (%(default)s)"
    )
    parser.add_argument("--faults", nargs="+", default=list(FAULTS), choices=list(FAULTS))
    parser.add_argument("--controllers", nargs="+", default=list(CONTROLLERS), choices=CONTROLLERS)
    parser.add_argument(
        "--onset", nargs=2, type=float, default=ONSET_S, help="fault onset range (s)"
    )
    parser.add_argument(
        "--json", nargs="?", const="-", metavar="FILE", help="write JSON (to stdout without FILE)"
    )
    parser.add_argument("--plot", metavar="DIR", help="write PNG figures to DIR")
    parser.add_argument(
        "--page",
        type=Path,
        default=None,
        help="also write the tables as a results page with its provenance, e.g. "
        "docs/results/f15_control.md",
    )
    args = parser.parse_args(argv)
    pin_single_thread()
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    results, traces = {}, {}
    for fault in args.faults:
        results[fault], traces[fault] = {}, {}
        for name in args.controllers:
            results[fault][name], traces[fault][name] = run_controller(
                name, fault, seeds, args.episode_time, args.onset
            )
    table_out = sys.stderr if args.json == "-" else sys.stdout
    for fault, by_controller in results.items():
        print_table(fault, by_controller, file=table_out)
    document = {
        "seeds": seeds,
        "episode_time_s": args.episode_time,
        "onset_s": list(args.onset),
        "faults": results,
    }
    if args.json == "-":
        print(json.dumps(document, indent=1))
    elif args.json:
        Path(args.json).write_text(json.dumps(document, indent=1))
    if args.plot:
        plot(traces, args.plot)
    if args.page is not None:
        from agents.benchmark.pages import command_line, figure_links, write_page

        tables = io.StringIO()
        for fault, by_controller in results.items():
            print_table(fault, by_controller, file=tables)
        write_page(
            args.page,
            "F-15 control through a stabilator fault",
            f"```text\n{tables.getvalue().strip()}\n```" + figure_links(args.plot, args.page),
            command_line(__file__, argv),
        )


if __name__ == "__main__":
    main()
