"""Reproduce Table 1 of Williams (stationkeeping of a rigid tether, eq. 29) side by side.

For N = 20, 30, 40, 50, 60: the paper's NPSOL and proposed columns, our quasi-linearization
with the paper's terminal-costate convention (lambda_N = 1/2 S_f (x_N - psi)), and ours with the
exact condition (QL and Newton): J, iterations, converged or not, seconds per solve. The true
optimum of the continuous problem is printed below. ``--peer`` adds a CasADi + IPOPT direct
Legendre-Gauss-Lobatto transcription (the modern stand-in for NPSOL) when casadi is installed.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from controllers.threads import pin_single_thread

DEGREES = (20, 30, 40, 50, 60)
# Williams, Table 1: J and CPU seconds (Pentium 4, MATLAB 6.5). N = 20 did not converge.
PAPER_NPSOL = {
    20: (11.0382090, 2.74),
    30: (11.0312212, 9.32),
    40: (11.0311210, 22.95),
    50: (11.0311207, 44.91),
    60: (11.0311207, 78.47),
}
PAPER_PROPOSED = {
    20: (None, None),
    30: (11.0275088, 0.56),
    40: (11.0310676, 1.04),
    50: (11.0311297, 1.61),
    60: (11.0311276, 2.39),
}
#: The optimum of the continuous problem, from a boundary-value solve of its necessary conditions
#: independent of the collocation; our exact-condition collocation reproduces it to 1e-9 at
#: N >= 80 (tested, docs/optimal_control.md).
TRUE_OPTIMUM = 11.0311206720
OURS = (("ql", "paper"), ("ql", "exact"), ("newton", "exact"))


def timed(function, repeat):
    """Result of the first call and the median wall time over ``repeat`` calls."""
    times, result = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - start)
    return result, float(np.median(times))


def measure(degrees, repeat, peer):
    from controllers.pseudospectral import solve_ocp
    from controllers.tether import STATIONKEEPING_X0, stationkeeping_problem

    problem = stationkeeping_problem()
    rows = []
    for degree in degrees:
        for method, source, bc in (
            ("npsol", PAPER_NPSOL, "direct"),
            ("proposed", PAPER_PROPOSED, "paper"),
        ):
            cost, seconds = source[degree]
            rows.append(
                dict(
                    N=degree,
                    method=f"paper-{method}",
                    bc=bc,
                    J=cost,
                    iterations=None,
                    success=cost is not None,
                    seconds=seconds,
                )
            )
        for method, bc in OURS:
            result, seconds = timed(
                lambda d=degree, m=method, b=bc: solve_ocp(
                    problem, STATIONKEEPING_X0, degree=d, method=m, terminal_costate=b
                ),
                repeat,
            )
            rows.append(
                dict(
                    N=degree,
                    method=method,
                    bc=bc,
                    J=result.cost,
                    iterations=result.iterations,
                    success=bool(result.success),
                    seconds=seconds,
                    message=result.message,
                )
            )
        if peer:
            from controllers.peers.casadi_lgl import solve_lgl_ipopt
            from controllers.tether import rigid_dynamics_casadi

            direct = solve_lgl_ipopt(problem, rigid_dynamics_casadi, STATIONKEEPING_X0, degree)
            rows.append(
                dict(
                    N=degree,
                    method="ipopt-lgl",
                    bc="direct",
                    J=direct.cost,
                    iterations=direct.iterations,
                    success=direct.success,
                    seconds=direct.solve_seconds,
                    build_seconds=direct.build_seconds,
                    message=direct.status,
                )
            )
    return rows


def format_table(rows):
    lines = [
        f"{'N':>3}  {'method':<15} {'bc':<6} {'J':>14} {'J - J*':>11} {'iter':>5} "
        f"{'conv':>5} {'seconds':>10}"
    ]
    for row in rows:
        cost = "—" if row["J"] is None else f"{row['J']:.10f}"
        error = "—" if row["J"] is None else f"{row['J'] - TRUE_OPTIMUM:+.2e}"
        iterations = "—" if row["iterations"] is None else str(row["iterations"])
        seconds = "—" if row["seconds"] is None else f"{row['seconds']:.4g}"
        if "build_seconds" in row:
            seconds += f" (+{row['build_seconds']:.3g} build)"
        lines.append(
            f"{row['N']:>3}  {row['method']:<15} {row['bc']:<6} {cost:>14} {error:>11} "
            f"{iterations:>5} {'yes' if row['success'] else 'NO':>5} {seconds:>10}"
        )
    lines.append(f"\nTrue optimum of the continuous problem J* = {TRUE_OPTIMUM:.10f}")
    lines.append("paper-* rows: Williams' Table 1 (CPU seconds on a Pentium 4 in MATLAB 6.5);")
    lines.append("bc 'paper' = lambda_N = 1/2 S_f (x_N - psi), the convention that reproduces it;")
    lines.append("bc 'direct' = a direct transcription (no costates).")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    parser.add_argument(
        "--peer",
        action="store_true",
        help="add CasADi + IPOPT direct LGL transcription rows (needs casadi)",
    )
    parser.add_argument(
        "--degrees",
        type=int,
        nargs="+",
        default=list(DEGREES),
        help="polynomial degrees N (default: %(default)s)",
    )
    parser.add_argument(
        "--repeat",
        type=int,
        default=5,
        help="solves per row; the median time is reported (default: %(default)s)",
    )
    parser.add_argument(
        "--page",
        type=Path,
        default=None,
        help="also write the table as a results page with its provenance, e.g. "
        "docs/results/table1.md",
    )
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error("--repeat must be >= 1")
    if args.peer:
        try:
            import casadi  # noqa: F401
        except ImportError:
            sys.exit("--peer needs casadi: pip install 'tether-rhc[peers]'")
    _limit = pin_single_thread()
    unknown = [d for d in args.degrees if d not in PAPER_NPSOL]
    if unknown:
        parser.error(f"the paper's table has N = {list(DEGREES)}, not {unknown}")
    rows = measure(args.degrees, args.repeat, args.peer)
    if args.json:
        print(json.dumps({"rows": rows, "true_optimum": TRUE_OPTIMUM}, indent=2))
    else:
        print(format_table(rows))
    if args.page is not None:
        from agents.benchmark.pages import command_line, write_page

        write_page(
            args.page,
            "Table 1 of Williams, reproduced",
            f"```text\n{format_table(rows)}\n```",
            command_line(__file__, argv),
        )


if __name__ == "__main__":
    main()
