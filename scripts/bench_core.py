"""Benchmark the pseudospectral solver against CasADi + IPOPT on Table 1's problem.

Cold solve (from the paper's constant guess) and warm re-solve (the previous solution shifted by
one 0.01 sample, as the receding horizon uses it) at N = 30 and 60, for the paper's
quasi-linearization and for Newton, one BLAS thread: median and minimum wall time over the
repeats (the machine is shared, so the minimum is the better estimate of the cost and the median
shows the load). IPOPT's solve of the direct LGL transcription at the same N in the same run
(graph building excluded, median and minimum of its solves), and the ratio of the medians.
"""

import argparse
import time

import numpy as np

from controllers.threads import pin_single_thread

SAMPLE = 0.01


def wall_ms(function, repeat):
    """(median, minimum) wall time of ``function()`` in milliseconds."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return 1e3 * float(np.median(times)), 1e3 * float(np.min(times))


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
    for degree in (30, 60):
        peer = None
        if have_peer:
            solves = [
                solve_lgl_ipopt(problem, rigid_dynamics_casadi, STATIONKEEPING_X0, degree, tol=1e-8)
                for _ in range(max(3, args.repeat // 10))
            ]
            seconds = [s.solve_seconds for s in solves]
            peer = 1e3 * float(np.median(seconds)), 1e3 * float(np.min(seconds))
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
    print("targets: Newton cold N=30 <= 2 ms, warm <= 0.5 ms, >= 20x faster than IPOPT")
    if not have_peer:
        print("IPOPT peer skipped: casadi is not installed (pip install 'tether-rhc[peers]')")


if __name__ == "__main__":
    main()
