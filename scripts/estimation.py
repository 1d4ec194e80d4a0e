"""F-15 fault estimation benchmark: the square-root filter against the EKF, UKF and FilterPy.

Monte Carlo on ``tether_env/F15Fault-v0``: each seed is flown once with the excitation SAS
(:class:`controllers.f15.ExcitationSAS`), and every filter runs on that same record
(same seeds, same noise). The filters estimate the 16 flight states and the gain k and offset b
of both stabilator halves (random walks in an augmented state).

Scenarios:

- A: full sensors at 50 Hz (airspeed, α, β, rates, attitude, altitude, accelerometers); the left
  stabilator locks where it is at a time drawn uniformly in [6, 10] s.
- B: degraded sensors at 10 Hz (no vanes, no accelerometers); the left stabilator goes hard over
  to +5° at the same times (the SAS alone loses the aircraft at +10°).
- A_jsbsim, the robustness row: scenario A with JSBSim's own f15 as the truth plant
  (:class:`tether_env.envs.f15_jsbsim.JSBSimF15FaultEnv`; the fault is realised through JSBSim's
  surface commands), our model still inside the filters and the SAS: model mismatch.

Filters: our SR-UKF (α = 1), our SR-UKF with α = 1e-3, our EKF (complex-step Jacobians), our
UKF, and FilterPy's UKF (α = 1; it calls the model once per sigma point, so by default it runs on
the first seed only, ``--filterpy-seeds``, and not in the robustness row: it checks the filter,
not the plant; ``--filterpy-steps`` shortens its runs). Prints a
table per scenario; ``--json`` writes the figures, ``--plot DIR`` the figures of one seed and
RMSE bars.
"""

import argparse
import io
import json
import sys
from pathlib import Path

import numpy as np

from agents.cli import positive
from controllers.threads import pin_single_thread
from tether_env.scenarios import (
    ESTIMATION_ONSET_S,
    ESTIMATION_SCENARIOS,
    ESTIMATION_TIME_S,
    f15_scenario,
)

_DEG = np.pi / 180.0
SCENARIOS = {
    "A": ("estimation_A", "ours"),
    "B": ("estimation_B", "ours"),
    "A_jsbsim": ("estimation_A", "jsbsim"),
}
"""The rows: a named scenario of :mod:`tether_env.scenarios` and the truth plant."""
FILTER_LABELS = {
    "srukf": "SR-UKF a=1",
    "srukf_small_alpha": "SR-UKF a=1e-3",
    "ekf": "EKF",
    "ukf": "UKF",
    "filterpy_ukf": "FilterPy UKF",
}
TRUTH_LABELS = {"ours": "ours (F15Plant)", "jsbsim": "JSBSim's f15"}


def make_env(scenario: str, episode_time: float, onset=ESTIMATION_ONSET_S):
    """The environment of a row: its named scenario at ``episode_time`` s with the fault's
    onset drawn in ``onset``, on our plant or JSBSim's f15."""
    name, truth = SCENARIOS[scenario]
    fault, sensors = ESTIMATION_SCENARIOS[name]
    kwargs = f15_scenario(fault, episode_time, onset, sensors).env_kwargs
    if truth == "jsbsim":
        from tether_env.envs.f15_jsbsim import JSBSimF15FaultEnv as environment
    else:
        from tether_env.envs.f15_fault import F15FaultEnv as environment
    return environment(**kwargs)


def run_scenario(
    scenario: str,
    seeds,
    episode_time: float,
    filterpy_seeds: int,
    filterpy_steps: int | None = None,
    onset=ESTIMATION_ONSET_S,
):
    """Figures of every filter in one scenario, and the runs of the first seed (for plots).

    FilterPy's UKF runs on the first ``filterpy_seeds`` seeds, on their first
    ``filterpy_steps`` steps (all when None)."""
    from controllers.f15 import (
        FILTER_KINDS,
        ExcitationSAS,
        F15EstimationModel,
        fly,
        run_filter,
        summarise_runs,
    )

    env = make_env(scenario, episode_time, onset)
    suite = env.config["sensors"]
    model = F15EstimationModel(env.plant, suite, env.trim, dt=env.dt)
    runs = {kind: [] for kind in FILTER_KINDS}
    runs["filterpy_ukf"] = []
    flights = []
    try:
        import filterpy  # noqa: F401

        has_filterpy = True
    except ImportError:
        has_filterpy = False
    agreement = []
    for i, seed in enumerate(seeds):
        record = fly(env, seed, ExcitationSAS(env.plant, env.trim, suite, dt=env.dt))
        flights.append(record)
        for kind in FILTER_KINDS:
            runs[kind].append(run_filter(model.make_filter(kind), model, record))
        if has_filterpy and i < filterpy_seeds:
            peer_record = record if filterpy_steps is None else record.head(filterpy_steps)
            peer = run_filter(model.make_filterpy(), model, peer_record, filterpy=True)
            runs["filterpy_ukf"].append(peer)
            ours = runs["srukf"][-1].estimates[: len(peer_record.t)]
            scale = np.maximum(1.0, np.abs(ours))
            agreement.append(float(np.nanmax(np.abs(peer.estimates - ours) / scale)))
    filters = {kind: summarise_runs(r) for kind, r in runs.items() if r}
    out = {
        "sensors": ESTIMATION_SCENARIOS[SCENARIOS[scenario][0]][1],
        "fault": ESTIMATION_SCENARIOS[SCENARIOS[scenario][0]][0],
        "truth": SCENARIOS[scenario][1],
        "seeds": list(seeds),
        "lost_aircraft": int(sum(f.terminated for f in flights)),
        "filters": filters,
    }
    if agreement:
        fp, sr = filters["filterpy_ukf"]["ms_per_step"], filters["srukf"]["ms_per_step"]
        out["filterpy_vs_srukf"] = {
            "max_relative_difference": max(agreement),
            "slowdown_median": fp["median"] / sr["median"],
        }
    return out, flights[0], {kind: r[0] for kind, r in runs.items() if r}


def _fmt(value, digits=3):
    return "-" if value is None else f"{value:.{digits}g}"


def print_table(name: str, result: dict, file=sys.stdout):
    print(
        f"\nScenario {name}: {result['sensors']} sensors, {result['fault']} left stabilator, "
        f"truth plant {TRUTH_LABELS[result['truth']]}, {len(result['seeds'])} seeds "
        f"({result['lost_aircraft']} flights lost)",
        file=file,
    )
    header = (
        f"{'filter':15} {'seeds':>5} {'V rmse':>8} {'a rmse':>8} {'att':>8} {'kL post':>8} "
        f"{'bL post':>8} {'ANEES pre':>9} {'in band':>7} {'ANIS':>6} {'t_det':>6} {'FA':>3} "
        f"{'ms med':>7} {'ms p95':>7} {'fb':>3} {'div':>3}"
    )
    print(header, file=file)
    for kind, f in result["filters"].items():
        r = f["rmse"]
        print(
            f"{FILTER_LABELS[kind]:15} {f['seeds']:5d} {_fmt(r['velocity_fps']['pre_fault']):>8} "
            f"{_fmt(r['alpha_deg']['pre_fault']):>8} {_fmt(r['attitude_deg']['pre_fault']):>8} "
            f"{_fmt(r['k_stabilator_left']['post_fault']):>8} "
            f"{_fmt(r['b_stabilator_left_deg']['post_fault']):>8} "
            f"{_fmt(f['anees']['pre_fault']):>9} {_fmt(f['share_in_band']['pre_fault'], 2):>7} "
            f"{_fmt(f['anis']):>6} {_fmt(f['t_detect_s']['median']):>6} "
            f"{f['false_alarms']:3d} {f['ms_per_step']['median']:7.2f} "
            f"{f['ms_per_step']['p95']:7.2f} {f['fallbacks']:3d} {f['divergences']:3d}",
            file=file,
        )
    band = next(iter(result["filters"].values()))["anees_band"]
    print(
        f"RMSE pre-fault (V ft/s, alpha deg, attitude deg), k and b (deg) of the left stabilator "
        f"post-fault; ANEES 95% band for the srukf seed count [{band[0]:.3f}, {band[1]:.3f}]; "
        "t_det median s after onset; FA false alarms; fb fallbacks; div divergences.",
        file=file,
    )
    if "filterpy_vs_srukf" in result:
        a = result["filterpy_vs_srukf"]
        print(
            f"FilterPy UKF vs our SR-UKF: max relative difference of the estimates "
            f"{a['max_relative_difference']:.2e}, FilterPy {a['slowdown_median']:.1f}x slower "
            "per step (median)",
            file=file,
        )


def plot(results, examples, directory):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from controllers.f15 import N_FILTER_STATE

    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    for name, (record, runs) in examples.items():
        run = runs["srukf"]
        fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
        panels = [
            (1, "u error (ft/s)", 1.0),
            (3, "w error (ft/s)", 1.0),
            (5, "pitch error (deg)", 1 / _DEG),
            (8, "q error (deg/s)", 1 / _DEG),
        ]
        for ax, (col, label, scale) in zip(axes.flat[:4], panels, strict=True):
            ax.plot(run.t, run.errors[:, col] * scale, lw=0.8, label="SR-UKF error")
            ax.fill_between(
                run.t, -3 * run.std[:, col] * scale, 3 * run.std[:, col] * scale,
                alpha=0.25, label="±3σ",
            )  # fmt: skip
            ax.axvline(record.onset, color="k", ls=":")
            ax.set_ylabel(label)
        ax_k, ax_b = axes.flat[4], axes.flat[5]
        truth_k, truth_b = record.params[:, 0], record.params[:, 4] / _DEG
        for kind, r in runs.items():
            ax_k.plot(r.t, r.estimates[:, N_FILTER_STATE], lw=0.8, label=FILTER_LABELS[kind])
            ax_b.plot(r.t, r.estimates[:, N_FILTER_STATE + 2] / _DEG, lw=0.8)
        ax_k.plot(record.t, truth_k, "k--", label="truth")
        ax_b.plot(record.t, truth_b, "k--")
        ax_k.set_ylabel("k left stabilator")
        ax_b.set_ylabel("b left stabilator (deg)")
        ax_k.legend(fontsize=7)
        axes.flat[0].legend(fontsize=7)
        for ax in axes[-1]:
            ax.set_xlabel("time (s)")
        fig.suptitle(f"Scenario {name}, seed {results[name]['seeds'][0]}")
        fig.tight_layout()
        fig.savefig(out / f"estimation_{name}_seed.png", dpi=90)
        plt.close(fig)
    groups = ["velocity_fps", "alpha_deg", "attitude_deg", "rates_deg_s"]
    fig, axes = plt.subplots(1, len(results), figsize=(6 * len(results), 4), squeeze=False)
    for ax, (name, result) in zip(axes[0], results.items(), strict=True):
        kinds = list(result["filters"])
        width = 0.8 / len(kinds)
        for j, kind in enumerate(kinds):
            values = [result["filters"][kind]["rmse"][g]["pre_fault"] or 0.0 for g in groups]
            ax.bar(np.arange(len(groups)) + j * width, values, width, label=FILTER_LABELS[kind])
        ax.set_xticks(np.arange(len(groups)) + 0.4 - width / 2, groups, fontsize=8)
        ax.set_title(f"Scenario {name}: pre-fault RMSE")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "estimation_rmse.png", dpi=90)
    plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--seeds", type=positive(int), default=20, help="Monte Carlo runs (%(default)s)"
    )
    parser.add_argument("--first-seed", type=int, default=0, help="seeds are consecutive")
    parser.add_argument(
        "--episode-time", type=positive(float), default=ESTIMATION_TIME_S, help="s (%(default)s)"
    )
    parser.add_argument(
        "--scenarios", nargs="+", default=list(SCENARIOS), choices=sorted(SCENARIOS)
    )
    parser.add_argument(
        "--filterpy-seeds", type=int, default=1, help="seeds FilterPy's UKF runs on (%(default)s)"
    )
    parser.add_argument(
        "--filterpy-steps",
        type=positive(int),
        help="steps of each FilterPy run (default: the episode)",
    )
    parser.add_argument(
        "--onset", nargs=2, type=float, default=ESTIMATION_ONSET_S, help="fault onset range (s)"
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
        "docs/results/estimation.md",
    )
    args = parser.parse_args(argv)
    pin_single_thread()
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    results, examples = {}, {}
    for name in args.scenarios:
        jsbsim_truth = SCENARIOS[name][1] == "jsbsim"
        result, record, runs = run_scenario(
            name,
            seeds,
            args.episode_time,
            0 if jsbsim_truth else min(args.filterpy_seeds, args.seeds),
            args.filterpy_steps,
            args.onset,
        )
        results[name], examples[name] = result, (record, runs)
    document = {"scenarios": results}
    table_out = sys.stderr if args.json == "-" else sys.stdout
    for name, result in results.items():
        print_table(name, result, file=table_out)
    if args.json == "-":
        print(json.dumps(document, indent=1))
    elif args.json:
        Path(args.json).write_text(json.dumps(document, indent=1))
    if args.plot:
        plot(results, examples, args.plot)
    if args.page is not None:
        from agents.benchmark.pages import command_line, figure_links, write_page

        tables = io.StringIO()
        for name, result in results.items():
            print_table(name, result, file=tables)
        write_page(
            args.page,
            "F-15 fault estimation: SR-UKF, UKF, EKF and FilterPy",
            f"```text\n{tables.getvalue().strip()}\n```" + figure_links(args.plot, args.page),
            command_line(__file__, argv),
        )


if __name__ == "__main__":
    main()
