"""Filter-in-the-loop control of the F-15 through a stabilator fault: three controllers.

On ``tether_env/F15Fault-v0`` (hold attitude and altitude; full sensors at 50 Hz), over the
same seeds:

1. ``lqr``: the fault-unaware LQR designed at trim, fed by the SR-UKF's state estimate.
2. ``adaptive_rhc``: receding-horizon control with the pseudospectral solver (Newton) on the
   linear model with the SR-UKF's current fault estimate, for each stabilator half the
   estimate tells from a healthy one (horizon 1 s, N = 10, 50 Hz).
3. ``oracle_rhc``: the same controller fed the true state and the true fault.

(:mod:`controllers.f15.control`). Faults (:data:`tether_env.scenarios.F15_FAULTS`): ``locked``
(the left stabilator freezes where it is, the environment's default fault), ``hard_over`` (it
runs to +5°) and ``loss_of_effectiveness`` (k = 0.05), at a time drawn uniformly in [8, 12] s.
Reports per controller: the environment's tracking cost per step before and after the onset
(mean over seeds with its Student-t 95 % interval), the post-fault cost's difference from the
LQR's paired by seed (with its interval), the airspeed term of the post-fault cost, the
loss-of-control rate, the control effort (mean |a − a_trim|² per step), the
recovery time (from onset until |roll| < 2°, |pitch error| < 1° and |altitude error| < 50 ft
hold to the end; :mod:`controllers.f15.metrics`, shared with the head-to-head benchmark), and
the latency of each decision (filter + controller) with the misses of the 20 ms deadline, plus
the solver's own latency, its failures and the adaptive model's rebuilds.
"""

import argparse
import io
import json
import sys
from pathlib import Path

import numpy as np
import scipy.stats

from agents.cli import positive
from controllers.evaluation import TimedPolicy, latency_summary
from controllers.f15 import episode_metrics, fault_onset
from controllers.threads import pin_single_thread
from tether_env.envs.f15_fault import TRACKING_ERROR_SCALE, TRACKING_ERROR_WEIGHT
from tether_env.physics.f15 import euler_from_quaternion
from tether_env.scenarios import F15_EPISODE_TIME_S as EPISODE_TIME_S
from tether_env.scenarios import F15_FAULTS as FAULTS
from tether_env.scenarios import F15_ONSET_S as ONSET_S
from tether_env.scenarios import f15_scenario

DEADLINE_S = 0.02
CONTROLLERS = ("lqr", "adaptive_rhc", "oracle_rhc")
AIRSPEED = 3  # the airspeed error among the environment's tracking errors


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
    """Mean, standard deviation, count and the Student-t 95 % interval of the mean (the mean
    itself for one value) of the values that exist; None if none does."""
    values = np.array([v for v in values if v is not None], dtype=float)
    if values.size == 0:
        return None
    mean = float(values.mean())
    half = 0.0
    if values.size > 1:
        spread = values.std(ddof=1) / np.sqrt(values.size)
        half = float(scipy.stats.t.ppf(0.975, values.size - 1) * spread)
    return {
        "mean": mean,
        "std": float(values.std()),
        "n": int(values.size),
        "ci95": [mean - half, mean + half],
    }


def airspeed_cost(episode, onset):
    """Mean per step after ``onset`` of the airspeed term of the environment's cost,
    w (ΔV / s)² with its weight w and scale s: the part of the cost that the slow speed mode
    carries (recovering from the start's ±5 ft/s), whatever the fault."""
    t = episode.info_array("time")[1:]
    states = episode.info_array("state")[1:]
    command = episode.info_array("command")[1:]
    error = np.linalg.norm(states[:, 3:6], axis=1) - command[:, 3]
    term = TRACKING_ERROR_WEIGHT[AIRSPEED] * (error / TRACKING_ERROR_SCALE[AIRSPEED]) ** 2
    after = t >= onset
    return float(term[after].mean()) if np.any(after) else None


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
        per_seed.append(
            {
                **episode_metrics(episode, env, onset),
                "airspeed_post_fault": airspeed_cost(episode, onset),
            }
        )
        traces.append((episode.info_array("time"), episode.info_array("state"), onset))
    out = {
        "cost_pre_fault": _stats([m["cost_pre_fault"] for m in per_seed]),
        "cost_post_fault": _stats([m["cost_post_fault"] for m in per_seed]),
        "airspeed_post_fault": _stats([m["airspeed_post_fault"] for m in per_seed]),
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


def paired_differences(results, reference="lqr"):
    """Add to every controller's results the seed-by-seed difference of its post-fault cost
    from the ``reference`` controller's (same seeds, same noise), with its 95 % interval: the
    seeds' spread (mostly the start's airspeed error, common to all) cancels in it."""
    if reference not in results:
        return
    base = [m["cost_post_fault"] for m in results[reference]["per_seed"]]
    for r in results.values():
        r[f"post_fault_minus_{reference}"] = _stats(
            [None if a is None or b is None else a - b
             for a, b in zip([m["cost_post_fault"] for m in r["per_seed"]], base, strict=True)]
        )  # fmt: skip


def _mean(stats):
    return "-" if stats is None else f"{stats['mean']:.3g}"


def _interval(stats):
    if stats is None:
        return "-"
    low, high = stats["ci95"]
    return f"{stats['mean']:.3g} [{low:.3g}, {high:.3g}]"


def print_table(fault, results, file=sys.stdout):
    print(f"\nFault: {fault} left stabilator", file=file)
    print(
        f"{'controller':13} {'cost pre [95% CI]':>30} {'cost post [95% CI]':>30} "
        f"{'post - lqr [95% CI]':>33} {'airspeed':>9} {'lost':>5}",
        file=file,
    )
    for name, r in results.items():
        print(
            f"{name:13} {_interval(r['cost_pre_fault']):>30} {_interval(r['cost_post_fault']):>30} "
            f"{_interval(r.get('post_fault_minus_lqr')):>33} "
            f"{_mean(r['airspeed_post_fault']):>9} "
            f"{r['loss_of_control_rate']:5.2f}",
            file=file,
        )
    print(
        f"{'controller':13} {'effort':>8} {'recov s':>8} {'lat med':>8} {'lat p95':>8} "
        f"{'lat max':>8} {'miss':>5} {'fail':>5} {'rebuilds':>8}",
        file=file,
    )
    for name, r in results.items():
        lat = r["decision_latency_ms"]
        print(
            f"{name:13} {_mean(r['control_effort']):>8} {_mean(r['recovery_s']):>8} "
            f"{lat['median']:8.2f} {lat['p95']:8.2f} {lat['max']:8.2f} "
            f"{lat['deadline_misses']:5d} {r.get('solver_failures', 0):5d} "
            f"{r.get('model_rebuilds', '-'):>8}",
            file=file,
        )
    print(
        "cost: the environment's tracking cost per step (mean over seeds, Student-t 95 % "
        "interval); post - lqr: paired by seed; airspeed: the airspeed term of the post-fault "
        "cost (mean); lost: share of episodes that lost control; lat: ms per decision "
        "(filter + controller); miss: decisions over 20 ms; fail: solver failures; rebuilds: "
        "models built (Riccati solution and re-trim), over all seeds.",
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
        paired_differences(results[fault])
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
