"""Benchmark the pseudospectral solver against CasADi + IPOPT on Table 1's problem.

Median cold solve (from the paper's constant guess) and warm re-solve (the previous solution
shifted by one 0.01 sample, as the receding horizon uses it) at N = 30 and 60, for the paper's
quasi-linearization and for Newton, one BLAS thread; IPOPT's solve of the direct LGL
transcription at the same N in the same run (graph building excluded), and the ratios.
"""

import argparse
import time

import numpy as np

from controllers.threads import pin_single_thread

SAMPLE = 0.01


def median_seconds(function, repeat):
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=30, help="timed solves per figure")
    args = parser.parse_args(argv)
    _limit = pin_single_thread()

    from controllers.pseudospectral import solve_ocp
    from controllers.tether_problems import STATIONKEEPING_X0, stationkeeping_problem

    problem = stationkeeping_problem()
    try:
        import casadi  # noqa: F401

        from controllers.peers.casadi_lgl import solve_lgl_ipopt
        from controllers.tether_problems import rigid_dynamics_casadi

        have_peer = True
    except ImportError:
        have_peer = False

    print(
        f"{'N':>3} {'method':<7} {'cold ms':>9} {'warm ms':>9} {'iter c/w':>9} "
        f"{'IPOPT ms':>9} {'IPOPT/cold':>10}"
    )
    for degree in (30, 60):
        peer_ms = None
        if have_peer:
            solves = [
                solve_lgl_ipopt(problem, rigid_dynamics_casadi, STATIONKEEPING_X0, degree, tol=1e-8)
                for _ in range(max(3, args.repeat // 10))
            ]
            peer_ms = 1e3 * float(np.median([s.solve_seconds for s in solves]))
        for method in ("newton", "ql"):
            cold = solve_ocp(problem, STATIONKEEPING_X0, degree=degree, method=method)
            cold_s = median_seconds(
                lambda d=degree, m=method: solve_ocp(
                    problem, STATIONKEEPING_X0, degree=d, method=m
                ),
                args.repeat,
            )
            shifted = cold.interpolate(SAMPLE)[0]
            warm_solve = lambda d=degree, m=method, c=cold, x=shifted: solve_ocp(  # noqa: E731
                problem, x, t0=SAMPLE, degree=d, method=m, guess=c
            )
            warm = warm_solve()
            warm_s = median_seconds(warm_solve, args.repeat)
            ratio = "—" if peer_ms is None else f"{peer_ms / (1e3 * cold_s):.1f}x"
            peer = "—" if peer_ms is None else f"{peer_ms:.2f}"
            print(
                f"{degree:>3} {method:<7} {1e3 * cold_s:>9.3f} {1e3 * warm_s:>9.3f} "
                f"{cold.iterations:>4}/{warm.iterations:<4} {peer:>9} {ratio:>10}"
            )
    print("targets: Newton cold N=30 <= 2 ms, warm <= 0.5 ms, >= 20x faster than IPOPT")
    if not have_peer:
        print("IPOPT peer skipped: casadi is not installed (pip install 'tether-rhc[peers]')")


if __name__ == "__main__":
    main()
