"""Where does the square-root sigma-point filter beat the EKF? A map over the F-15's estimation.

Each cell of the map is one combination of four axes (controllers.f15.sweep):

- initial uncertainty: today's start, 3x and 10x (the truth's perturbation of the trim and the
  filters' prior covariance scaled together, so that the prior stays right);
- manoeuvre: today's doublets (1 deg stabilator, 2 deg aileron), doublets 4x larger, and a
  rolling pull-up (pitch reference +20 deg at 45 deg bank for 1.5 s every 4 s);
- sensors: the full suite, the degraded one (10 Hz, no vanes or accelerometers), air data only
  (airspeed, alpha, beta, altitude);
- fault of the left stabilator: locked, hard over to +5 deg, loss of effectiveness (k = 0.05).

The design is two 3 x 3 maps through today's cell (full suite, lock, today's start and
doublets): initial uncertainty x manoeuvre, and sensors x fault; 17 cells in all.

Each seed of a cell is flown once and our SR-UKF (alpha = 1), our SR-UKF with alpha = 1e-3
and our EKF run on the same record. Per cell: the RMSE ratio SR-UKF / EKF of the left
stabilator's k and b (from 5 s after the onset) and of airspeed, alpha and attitude (whole
flight), pooled over the seeds, with a bootstrap 95 % interval paired by seed; the ANEES of
each filter, its divergences and detection times; the flights lost. In the tables a ratio is
followed by S when the interval lies below 1 (the SR-UKF wins), by E when it lies above 1 (the
EKF wins).

Run time: about 17 cells x seeds x (one EKF run, ~3.5 s, plus two SR-UKF runs, ~0.5 s each,
on an idle core); --workers 2 halves it. --quick is a reduced map (3 seeds of 8 s flights with
the fault at 1-2 s) that runs in a few minutes.
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from agents.cli import positive
from controllers.threads import pin_single_thread
from tether_env.scenarios import ESTIMATION_ONSET_S, ESTIMATION_TIME_S

FILTER_LABELS = {"srukf": "SR-UKF a=1", "srukf_small_alpha": "SR-UKF a=1e-3", "ekf": "EKF"}
METRIC_LABELS = {
    "k_stabilator_left": "k left stab",
    "b_stabilator_left_deg": "b left stab",
    "airspeed_fps": "airspeed",
    "alpha_deg": "alpha",
    "attitude_deg": "attitude",
}
QUICK = {"seeds": 3, "episode_time": 8.0, "onset": (1.0, 2.0)}
"""The reduced map of --quick."""
MAX_WORKERS = 2
NOISE_FILE = Path(__file__).with_name("estimation_process_noise.json")
DIVERGENCE_MARK = {None: "", "ours": " S", "reference": " E"}
COLOUR_LIMIT = 0.2
"""Colour range of the heat maps, ±log2 of the ratio (0.87 to 1.15), the same for every
metric; a ratio beyond it takes the end colour (its value is printed in the cell)."""


def _fmt(value, digits=3):
    return "-" if value is None else f"{value:.{digits}g}"


def ratio_text(entry: dict) -> str:
    """'ratio [low, high] S|E' of one paired_rmse_ratio entry with its winner."""
    if entry["ratio"] is None:
        return "-"
    ci = entry["ci95"]
    text = f"{entry['ratio']:.4f}" + (f" [{ci[0]:.4f}, {ci[1]:.4f}]" if ci else "")
    mark = {None: "", "ekf": " E"}.get(entry["winner"], " S")
    return text + mark


def _divergence_text(ours: dict, ekf: dict, test: dict) -> str:
    """Divergences of both filters, then the seeds where only one of them diverged, and the
    sign test's winner mark."""
    return (
        f"{ours['divergences']} / {ekf['divergences']} "
        f"({test['only_ours']} / {test['only_reference']})" + DIVERGENCE_MARK[test["winner"]]
    )


def cell_table(results: dict, kind: str) -> str:
    """Markdown table: every cell's ratios of one SR-UKF kind, its and the EKF's ANEES,
    divergences, fallbacks and detection times, and the flights lost."""
    header = [
        "cell", *METRIC_LABELS.values(), "ANEES post (S/E)", "div S/E (only S/E)", "fb (S/E)",
        "t_det s (S/E)", "missed (S/E)",
    ]  # fmt: skip
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for name, cell in results.items():
        ours, ekf = cell["filters"][kind], cell["filters"]["ekf"]
        lines.append(
            "| "
            + " | ".join(
                [
                    f"{name} (lost {cell['flights_lost']})",
                    *(ratio_text(cell["ratios"][kind][m]) for m in METRIC_LABELS),
                    f"{_fmt(ours['anees']['post_fault'])} / {_fmt(ekf['anees']['post_fault'])}",
                    _divergence_text(ours, ekf, cell["divergence_tests"][kind]),
                    f"{ours['fallbacks']} / {ekf['fallbacks']}",
                    f"{_fmt(ours['t_detect_s']['median'])} / {_fmt(ekf['t_detect_s']['median'])}",
                    f"{ours['t_detect_s']['missed']} / {ekf['t_detect_s']['missed']}",
                ]
            )
            + " |"
        )
    return "\n".join(lines)


def envelope_table(results: dict) -> str:
    """Markdown table of what each cell flew: flights lost, out of the load-factor limits,
    the extremes of alpha and load factor."""
    lines = [
        "| cell | seeds | flights lost | beyond load limits | alpha max (deg) | load factor (g) |",
        "|---|---|---|---|---|---|",
    ]
    for name, cell in results.items():
        low, high = cell["load_factor"]
        lines.append(
            f"| {name} | {len(cell['seeds'])} | {cell['flights_lost']} | "
            f"{cell['out_of_envelope']} | {cell['alpha_max_deg']:.1f} | {low:.2f} .. {high:.2f} |"
        )
    return "\n".join(lines)


def wins(results: dict) -> list[str]:
    """One line per SR-UKF kind: the cells and metrics where a filter wins significantly."""
    lines = []
    for kind in FILTER_LABELS:
        if kind == "ekf":
            continue
        found = {"S": [], "E": []}
        for name, cell in results.items():
            for metric, entry in cell["ratios"][kind].items():
                if entry["winner"] is not None:
                    side = "E" if entry["winner"] == "ekf" else "S"
                    found[side].append(f"{METRIC_LABELS[metric]} in {name} ({entry['ratio']:.4f})")
            test = cell["divergence_tests"][kind]
            if test["winner"] is not None:
                side = "S" if test["winner"] == "ours" else "E"
                found[side].append(
                    f"fewer divergences in {name} ({test['only_ours']} seeds only the SR-UKF, "
                    f"{test['only_reference']} only the EKF diverged, p = {test['p_value']:.2g})"
                )
        if not found["S"] and not found["E"]:
            lines.append(f"- {FILTER_LABELS[kind]}: neither filter wins significantly anywhere.")
            continue
        for side, who in (("S", FILTER_LABELS[kind]), ("E", "EKF")):
            where = "; ".join(found[side]) if found[side] else "nowhere"
            lines.append(f"- {FILTER_LABELS[kind]} vs EKF, {who} better: {where}")
    return lines


def _grid_entries(results: dict, kind: str, metric: str, rows, columns):
    """(i, j, cell figures, ratio entry) of every cell of one grid that was run."""
    from controllers.f15.sweep import Cell

    (row_axis, row_levels), (column_axis, column_levels) = rows, columns
    for i, r in enumerate(row_levels):
        for j, c in enumerate(column_levels):
            name = Cell(**{row_axis: r, column_axis: c}).name
            if name in results:
                yield i, j, results[name], results[name]["ratios"][kind][metric]


def plot(results: dict, directory):
    """One heat map per metric: log2 of the RMSE ratio in each grid, per SR-UKF kind, on the
    colour scale :data:`COLOUR_LIMIT`; a cell whose interval excludes 1 is framed; divergences
    SR-UKF/EKF noted."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    from controllers.f15.sweep import GRIDS

    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    kinds = [k for k in FILTER_LABELS if k != "ekf"]
    for metric, label in METRIC_LABELS.items():
        fig, axes = plt.subplots(len(kinds), len(GRIDS), figsize=(11, 8), squeeze=False)
        for row, kind in enumerate(kinds):
            for col, (grid, (rows, columns)) in enumerate(GRIDS.items()):
                ax = axes[row, col]
                values = np.full((len(rows[1]), len(columns[1])), np.nan)
                for i, j, cell, entry in _grid_entries(results, kind, metric, rows, columns):
                    ours, ekf = cell["filters"][kind], cell["filters"]["ekf"]
                    text = f"div {ours['divergences']}/{ekf['divergences']}"
                    if entry["ratio"] is not None:
                        values[i, j] = np.log2(entry["ratio"])
                        ci = entry["ci95"]
                        text = (
                            f"{entry['ratio']:.4f}\n"
                            + (f"[{ci[0]:.4f}, {ci[1]:.4f}]\n" if ci else "")
                            + text
                        )
                    ax.text(j, i, text, ha="center", va="center", fontsize=7)
                    if entry["winner"] is not None:
                        ax.add_patch(
                            Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, lw=2.5, ec="k")
                        )
                image = ax.imshow(values, cmap="RdBu_r", vmin=-COLOUR_LIMIT, vmax=COLOUR_LIMIT)
                ax.set_xticks(range(len(columns[1])), columns[1], fontsize=7)
                ax.set_yticks(range(len(rows[1])), rows[1], fontsize=7)
                ax.set_xlabel(columns[0])
                ax.set_ylabel(rows[0])
                ax.set_title(f"{FILTER_LABELS[kind]} / EKF, {grid}", fontsize=9)
                fig.colorbar(image, ax=ax, label="log2 RMSE ratio", extend="both")
        fig.suptitle(
            f"RMSE ratio of {label} (blue: SR-UKF lower; framed: 95 % interval excludes 1; "
            "div: divergent seeds SR-UKF/EKF)",
            fontsize=10,
        )
        fig.tight_layout()
        fig.savefig(out / f"map_{metric}.png", dpi=90)
        plt.close(fig)


def report(results: dict, args) -> str:
    """The tables printed and written to the page."""
    noise = f"row {args.noise_row}'s tuned" if args.noise_row else "the model's default"
    parts = [
        f"{args.seeds} seeds per cell, {args.episode_time:g} s flights, fault onset drawn in "
        f"[{args.onset[0]:g}, {args.onset[1]:g}] s, {noise} process noise. "
        "Ratio = RMSE of the SR-UKF / RMSE of the EKF, pooled over the seeds in which neither "
        "diverged [bootstrap 95 % interval, paired by seed]; S: the SR-UKF is significantly "
        "better, E: the EKF is. ANEES post-fault of the SR-UKF / the EKF. div: divergent seeds "
        "of each filter, in brackets the seeds where only that filter diverged (S or E: "
        "significantly fewer, exact sign test on those seeds). fb: the filters' numerical "
        "fallbacks. t_det: median detection time after the onset (first estimated k of the "
        f"left stabilator below {args.detection_threshold:g}), missed: seeds without detection.",
        "Where a filter wins significantly:",
        "\n".join(wins(results)),
    ]
    for kind in FILTER_LABELS:
        if kind != "ekf":
            parts += [f"{FILTER_LABELS[kind]} against the EKF:", cell_table(results, kind)]
    parts += ["The flights:", envelope_table(results)]
    return "\n\n".join(parts)


def main(argv=None):
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--seeds", type=positive(int), default=20, help="seeds per cell (%(default)s)"
    )
    parser.add_argument("--first-seed", type=int, default=0, help="seeds are consecutive")
    parser.add_argument(
        "--workers",
        type=int,
        default=1,
        choices=range(1, MAX_WORKERS + 1),
        metavar=f"1..{MAX_WORKERS}",
        help="processes (%(default)s; 2 only on an otherwise idle machine)",
    )
    parser.add_argument(
        "--cells",
        nargs="+",
        metavar="CELL",
        help="run only these cells, named uncertainty/manoeuvre/sensors/fault, e.g. "
        "today/doublets/full/locked (default: the whole map)",
    )
    parser.add_argument(
        "--episode-time", type=positive(float), default=ESTIMATION_TIME_S, help="s (%(default)s)"
    )
    parser.add_argument(
        "--onset", nargs=2, type=float, default=ESTIMATION_ONSET_S, help="fault onset range (s)"
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help=f"reduced map: {QUICK['seeds']} seeds of {QUICK['episode_time']:g} s flights, "
        f"onset in {list(QUICK['onset'])} s (overrides --seeds, --episode-time, --onset)",
    )
    parser.add_argument(
        "--noise-row",
        metavar="ROW",
        help="process noise of the filters and the detection threshold: ROW's tuned ones in "
        "--noise-file (written by scripts/estimation.py --tune, e.g. A); default: the model's "
        "untuned noise and controllers.f15.flights.DETECTION_THRESHOLD",
    )
    parser.add_argument(
        "--noise-file",
        type=Path,
        default=NOISE_FILE,
        help="JSON of tuned process noise per row (%(default)s)",
    )
    parser.add_argument(
        "--json", nargs="?", const="-", metavar="FILE", help="write JSON (to stdout without FILE)"
    )
    parser.add_argument("--plot", metavar="DIR", help="write the heat maps (PNG) to DIR")
    parser.add_argument(
        "--page",
        type=Path,
        help="also write the tables as a results page with its provenance, e.g. "
        "docs/results/estimation_map.md",
    )
    args = parser.parse_args(argv)
    if args.quick:
        args.seeds, args.episode_time = QUICK["seeds"], QUICK["episode_time"]
        args.onset = list(QUICK["onset"])
    pin_single_thread()
    from tqdm import tqdm

    from controllers.f15.flights import DETECTION_THRESHOLD
    from controllers.f15.sweep import MAP_CELLS, Cell, run_map

    cells = [Cell.from_name(n) for n in args.cells] if args.cells else list(MAP_CELLS)
    process_std, args.detection_threshold = None, DETECTION_THRESHOLD
    if args.noise_row is not None:
        entries = json.loads(args.noise_file.read_text()) if args.noise_file.exists() else {}
        if args.noise_row not in entries:
            parser.error(f"no tuned process noise for {args.noise_row!r} in {args.noise_file}")
        process_std = entries[args.noise_row]["process_std"]
        detection = entries[args.noise_row].get("detection", {})
        args.detection_threshold = detection.get("threshold", DETECTION_THRESHOLD)
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    with tqdm(total=len(cells) * args.seeds, desc="cell x seed", file=sys.stderr) as bar:
        results = run_map(
            cells,
            seeds,
            args.workers,
            args.episode_time,
            tuple(args.onset),
            bar.update,
            process_std,
            args.detection_threshold,
        )
    text = report(results, args)
    print(text, file=sys.stderr if args.json == "-" else sys.stdout)
    document = {
        "process_noise": args.noise_row or "default",
        "detection_threshold": args.detection_threshold,
        "seeds": list(seeds),
        "episode_time": args.episode_time,
        "onset": list(args.onset),
        "cells": results,
    }
    if args.json == "-":
        print(json.dumps(document, indent=1))
    elif args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(document, indent=1))
    if args.plot:
        plot(results, args.plot)
    if args.page is not None:
        from agents.benchmark.pages import command_line, figure_links, write_page

        write_page(
            args.page,
            "F-15 estimation map: where the SR-UKF beats the EKF",
            text + figure_links(args.plot, args.page),
            command_line(__file__, argv),
        )


if __name__ == "__main__":
    main()
