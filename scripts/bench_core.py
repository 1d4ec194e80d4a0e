"""Benchmark the pseudospectral solver against CasADi + IPOPT on Table 1's problem.

Cold solve (from the paper's constant guess) and warm re-solve (the previous solution shifted by
one 0.01 sample, as the receding horizon uses it) at N = 30 and 60, for the paper's
quasi-linearization and for Newton, one BLAS thread: median and minimum wall time over the
repeats (the machine is shared, so the minimum is the better estimate of the cost and the median
shows the load). IPOPT's solve of the direct LGL transcription at the same N in the same run
(graph building excluded, median and minimum of its solves), and the ratio of the medians.

Last, the targets at N = 30 (Newton): cold <= 1.0 ms and >= 25x faster than IPOPT, warm
<= 0.35 ms, each beside the numpy path of the same solver (``use_kernels=False``) timed
interleaved with it, and the top of the profile of a missed target.
"""

import argparse
import time

import numpy as np

from controllers.profiling import TargetTable, profile_top
from controllers.threads import pin_single_thread

SAMPLE = 0.01
TARGET_COLD_MS, TARGET_WARM_MS, TARGET_VS_IPOPT = 1.0, 0.35, 25.0


def wall_ms(function, repeat):
    """(median, minimum) wall time of ``function()`` in milliseconds."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return 1e3 * float(np.median(times)), 1e3 * float(np.min(times))


def interleaved_ms(functions, repeat):
    """{name: (median, minimum)} wall time in ms, the functions called in turn, so that the
    shared machine's load hits them alike."""
    times = {name: [] for name in functions}
    for _ in range(repeat):
        for name, function in functions.items():
            start = time.perf_counter()
            function()
            times[name].append(time.perf_counter() - start)
    return {name: (1e3 * float(np.median(t)), 1e3 * float(np.min(t))) for name, t in times.items()}


def kernel_targets(problem, x0, repeat, ipopt_ms):
    """The N = 30 Newton targets, the kernels beside the numpy path (interleaved)."""
    from controllers.pseudospectral import solve_ocp

    solves = {}
    for kernels in (True, False):
        cold = solve_ocp(problem, x0, degree=30, use_kernels=kernels)
        shifted = cold.interpolate(SAMPLE)[0]
        solves[("cold", kernels)] = lambda k=kernels: solve_ocp(
            problem, x0, degree=30, use_kernels=k
        )
        solves[("warm", kernels)] = lambda k=kernels, c=cold, x=shifted: solve_ocp(
            problem, x, t0=SAMPLE, degree=30, guess=c, use_kernels=k
        )
    for solve in solves.values():  # compiled (or loaded from the cache) before timing
        solve()
    ms = interleaved_ms(solves, repeat)
    table = TargetTable("Targets, Newton N = 30 (medians; numpy path = use_kernels=False)")
    cold, cold_numpy = ms[("cold", True)][0], ms[("cold", False)][0]
    warm, warm_numpy = ms[("warm", True)][0], ms[("warm", False)][0]
    table.add(
        "cold solve vs numpy path", cold, "ms", target=TARGET_COLD_MS,
        peer=f"numpy path {cold_numpy:.3f} ms", ratio=cold_numpy / cold, ratio_label="numpy/ours",
    )  # fmt: skip
    table.add(
        "warm re-solve vs numpy path", warm, "ms", target=TARGET_WARM_MS,
        peer=f"numpy path {warm_numpy:.3f} ms", ratio=warm_numpy / warm, ratio_label="numpy/ours",
    )  # fmt: skip
    if ipopt_ms is not None:
        table.add(
            "cold solve vs CasADi + IPOPT", cold, "ms", peer=f"IPOPT {ipopt_ms:.3f} ms",
            ratio=ipopt_ms / cold, ratio_target=TARGET_VS_IPOPT, ratio_label="IPOPT/ours",
        )  # fmt: skip
    table.print()
    for (kind, kernels), solve in solves.items():
        target = TARGET_COLD_MS if kind == "cold" else TARGET_WARM_MS
        if kernels and ms[(kind, kernels)][0] > target:
            print(f"profile of the {kind} solve: {profile_top(solve, 50)}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=30, help="timed solves per figure")
    args = parser.parse_args(argv)
    _limit = pin_single_thread()

    from controllers.pseudospectral import solve_ocp
    from controllers.tether import STATIONKEEPING_X0, stationkeeping_problem

    problem = stationkeeping_problem()
    try:
        import casadi  # noqa: F401

        from controllers.peers.casadi_lgl import solve_lgl_ipopt
        from controllers.tether import rigid_dynamics_casadi

        have_peer = True
    except ImportError:
        have_peer = False

    print(
        f"{'N':>3} {'method':<7} {'cold ms med/min':>16} {'warm ms med/min':>16} "
        f"{'iter c/w':>9} {'LU c/w':>7} {'IPOPT ms med/min':>17} {'IPOPT/cold':>10} "
        f"{'IPOPT/warm':>10}"
    )
    ipopt_ms = None
    for degree in (30, 60):
        peer = None
        if have_peer:
            solves = [
                solve_lgl_ipopt(problem, rigid_dynamics_casadi, STATIONKEEPING_X0, degree, tol=1e-8)
                for _ in range(max(3, args.repeat // 10))
            ]
            seconds = [s.solve_seconds for s in solves]
            peer = 1e3 * float(np.median(seconds)), 1e3 * float(np.min(seconds))
            if degree == 30:
                ipopt_ms = peer[0]
        for method in ("newton", "ql"):
            cold = solve_ocp(problem, STATIONKEEPING_X0, degree=degree, method=method)
            cold_ms = wall_ms(
                lambda d=degree, m=method: solve_ocp(
                    problem, STATIONKEEPING_X0, degree=d, method=m
                ),
                args.repeat,
            )
            shifted = cold.interpolate(SAMPLE)[0]
            warm_solve = lambda d=degree, m=method, c=cold, x=shifted: solve_ocp(  # noqa: E731
                problem, x, t0=SAMPLE, degree=d, method=m, guess=c
            )
            factored = cold.linear_solver.factorizations
            warm = warm_solve()
            warm_factored = cold.linear_solver.factorizations - factored
            cold_factored = solve_ocp(
                problem, STATIONKEEPING_X0, degree=degree, method=method
            ).linear_solver.factorizations
            warm_ms = wall_ms(warm_solve, args.repeat)
            peer_text = "—" if peer is None else f"{peer[0]:.2f}/{peer[1]:.2f}"
            cold_ratio = "—" if peer is None else f"{peer[0] / cold_ms[0]:.1f}x"
            warm_ratio = "—" if peer is None else f"{peer[0] / warm_ms[0]:.1f}x"
            print(
                f"{degree:>3} {method:<7} {cold_ms[0]:>8.3f}/{cold_ms[1]:<7.3f} "
                f"{warm_ms[0]:>8.3f}/{warm_ms[1]:<7.3f} {cold.iterations:>4}/{warm.iterations:<4} "
                f"{cold_factored:>3}/{warm_factored:<3} {peer_text:>17} {cold_ratio:>10} "
                f"{warm_ratio:>10}"
            )
    if not have_peer:
        print("IPOPT peer skipped: casadi is not installed (pip install 'tether-rhc[peers]')")
    kernel_targets(problem, STATIONKEEPING_X0, args.repeat, ipopt_ms)


if __name__ == "__main__":
    main()
