"""Time per predict+update of the SR-UKF, our UKF, our EKF and FilterPy's UKF on one model.

The model is a chain of six pendulums coupled by springs (12 states) with the sine of every angle
and the first rate measured (7 measurements). All filters run on the same measurement sequence
with one BLAS thread, stepped in turn; the figures are the median and 95th percentile over the
steps of one run. FilterPy calls the model once per sigma point; ours call it once per step with
every point, so the ratio grows with the cost of one model call. Two discretisations of the same
chain show that: one semi-implicit Euler step per sample (a cheap call, with analytic EKF
Jacobians), and four RK4 substeps per sample (the kind of model the plants in this project use).

Target: the SR-UKF's step >= 15x faster than FilterPy's (a compact table of the figures, the
ratios and the targets closes the run, with the top of the profile of a missed target).

Run: ``python scripts/bench_filters.py``, ``python scripts/bench.py filters`` or ``make bench``.
"""

import argparse
import time

import numpy as np

from controllers.profiling import TargetTable, profile_top
from controllers.threads import pin_single_thread

N_PENDULUMS = 6
DT, SPRING, DAMPING = 0.05, 0.5, 0.1
N_STATES = 2 * N_PENDULUMS
_LAPLACIAN = 2 * np.eye(N_PENDULUMS) - np.eye(N_PENDULUMS, k=1) - np.eye(N_PENDULUMS, k=-1)


RK4_SUBSTEPS = 4
TARGET_VS_FILTERPY = 15.0


def _acceleration(theta, rate):
    return -np.sin(theta) - SPRING * theta @ _LAPLACIAN - DAMPING * rate


def fx(X, u=None):
    """Semi-implicit Euler step of the chain; X has shape (n,) or (k, n)."""
    theta, rate = X[..., :N_PENDULUMS], X[..., N_PENDULUMS:]
    rate = rate + DT * _acceleration(theta, rate)
    return np.concatenate([theta + DT * rate, rate], axis=-1)


def fx_rk4(X, u=None):
    """The same chain integrated by RK4 substeps over one sample."""
    h = DT / RK4_SUBSTEPS

    def rhs(Y):
        theta, rate = Y[..., :N_PENDULUMS], Y[..., N_PENDULUMS:]
        return np.concatenate([rate, _acceleration(theta, rate)], axis=-1)

    for _ in range(RK4_SUBSTEPS):
        k1 = rhs(X)
        k2 = rhs(X + 0.5 * h * k1)
        k3 = rhs(X + 0.5 * h * k2)
        k4 = rhs(X + h * k3)
        X = X + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return X


def hx(X):
    return np.concatenate([np.sin(X[..., :N_PENDULUMS]), X[..., N_PENDULUMS : N_PENDULUMS + 1]], -1)


def jacobian_fx(x, u=None):
    d_rate = np.block(
        [
            DT * (-np.diag(np.cos(x[:N_PENDULUMS])) - SPRING * _LAPLACIAN),
            (1 - DT * DAMPING) * np.eye(N_PENDULUMS),
        ]
    )
    d_theta = np.hstack([np.eye(N_PENDULUMS), np.zeros((N_PENDULUMS, N_PENDULUMS))]) + DT * d_rate
    return np.vstack([d_theta, d_rate])


def jacobian_hx(x):
    H = np.zeros((N_PENDULUMS + 1, N_STATES))
    H[:N_PENDULUMS, :N_PENDULUMS] = np.diag(np.cos(x[:N_PENDULUMS]))
    H[N_PENDULUMS, N_PENDULUMS] = 1.0
    return H


Q = np.diag(np.r_[np.full(N_PENDULUMS, 1e-6), np.full(N_PENDULUMS, 1e-4)])
R = np.diag(np.r_[np.full(N_PENDULUMS, 1e-4), 1e-4])
X0 = np.r_[np.linspace(0.5, -0.5, N_PENDULUMS), np.zeros(N_PENDULUMS)]
P0 = 0.01 * np.eye(N_STATES)


def measurements(model, steps, seed=0):
    rng = np.random.default_rng(seed)
    x = X0 + 0.1 * rng.normal(size=N_STATES)
    zs = np.empty((steps, R.shape[0]))
    for k in range(steps):
        x = model(x) + rng.multivariate_normal(np.zeros(N_STATES), Q)
        zs[k] = hx(x) + rng.multivariate_normal(np.zeros(R.shape[0]), R)
    return zs


def time_interleaved(filters, zs, steps):
    """Microseconds per predict+update of every filter, stepping them in turn.

    Interleaving makes load from other processes hit every filter alike; filter ``name`` runs
    the first ``steps[name]`` measurements.
    """
    times = {name: [] for name in filters}
    for k, z in enumerate(zs):
        for name, filt in filters.items():
            if k >= steps[name]:
                continue
            start = time.perf_counter_ns()
            filt.predict()
            filt.update(z)
            times[name].append(time.perf_counter_ns() - start)
    return {name: np.array(t) / 1e3 for name, t in times.items()}


def run_case(title, model, jacobians, steps, filterpy_steps, table=None):
    """Time every filter on ``model`` and print the table and the ratios against the targets.

    ``table`` (a :class:`~controllers.profiling.TargetTable`) receives the SR-UKF's row; the
    return value is whether its target is met (None without FilterPy) and the SR-UKF."""
    from controllers.filters import ExtendedKalmanFilter, SquareRootUKF, UnscentedKalmanFilter

    zs = measurements(model, steps)
    filters = {
        "SR-UKF": SquareRootUKF(model, hx, Q, R, X0, P0),
        "UKF (ours)": UnscentedKalmanFilter(model, hx, Q, R, X0, P0),
        "EKF complex-step Jacobians": ExtendedKalmanFilter(model, hx, Q, R, X0, P0),
    }
    if jacobians is not None:
        filters["EKF analytic Jacobians"] = ExtendedKalmanFilter(
            model, hx, Q, R, X0, P0, jacobians=jacobians
        )
    limits = dict.fromkeys(filters, steps)
    try:
        from filterpy.kalman import MerweScaledSigmaPoints
        from filterpy.kalman import UnscentedKalmanFilter as FilterPyUKF
    except ImportError:
        FilterPyUKF = None
    if FilterPyUKF is not None:
        points = MerweScaledSigmaPoints(N_STATES, alpha=1.0, beta=2.0, kappa=0.0)
        reference = FilterPyUKF(
            N_STATES, R.shape[0], DT, hx=hx, fx=lambda x, dt: model(x), points=points
        )
        reference.x, reference.P, reference.Q, reference.R = X0.copy(), P0.copy(), Q, R
        filters["FilterPy UKF"] = reference
        limits["FilterPy UKF"] = min(filterpy_steps, steps)
    warmup = 50
    results = {
        name: times[warmup:] for name, times in time_interleaved(filters, zs, limits).items()
    }

    base = np.median(results["SR-UKF"])
    print(f"\n{title}: {N_STATES} states, {R.shape[0]} measurements, one BLAS thread")
    header = ("filter", "median µs", "p95 µs", "median / SR-UKF", "fallbacks")
    print(f"{header[0]:28s} {header[1]:>10s} {header[2]:>10s} {header[3]:>16s} {header[4]:>10s}")
    for name, times in results.items():
        fallbacks = filters[name].stats.fallbacks if name != "FilterPy UKF" else "-"
        print(
            f"{name:28s} {np.median(times):10.1f} {np.percentile(times, 95):10.1f} "
            f"{np.median(times) / base:16.2f} {fallbacks!s:>10s}"
        )
    if FilterPyUKF is not None:
        check = SquareRootUKF(model, hx, Q, R, X0, P0)
        for z in zs[: limits["FilterPy UKF"]]:
            check.predict()
            check.update(z)
        agreement = max(np.abs(check.x - reference.x).max(), np.abs(check.P - reference.P).max())
        speedup = np.median(results["FilterPy UKF"]) / base
        verdict = "met" if speedup >= TARGET_VS_FILTERPY else "NOT met"
        print(
            f"FilterPy UKF / SR-UKF = {speedup:.1f}x (target >= {TARGET_VS_FILTERPY:g}x): {verdict}"
        )
        print(f"max |SR-UKF - FilterPy UKF| in x and P after its run: {agreement:.1e}")
        met = None
        if table is not None:
            met = table.add(
                title, base, "µs", peer=f"FilterPy {np.median(results['FilterPy UKF']):.1f} µs",
                ratio=speedup, ratio_target=TARGET_VS_FILTERPY, ratio_label="FilterPy/ours",
            )  # fmt: skip
    else:
        met = None
        print("filterpy not installed: no FilterPy comparison")
    for ekf in ("EKF analytic Jacobians", "EKF complex-step Jacobians"):
        if ekf in results:
            ratio = base / np.median(results[ekf])
            print(
                f"SR-UKF / {ekf} = {ratio:.2f} (target <= 2): {'met' if ratio <= 2 else 'NOT met'}"
            )
    return met, (filters["SR-UKF"], zs)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="steps for our filters")
    parser.add_argument("--filterpy-steps", type=int, default=400, help="steps for FilterPy")
    args = parser.parse_args(argv)
    _limit = pin_single_thread()  # the limit lasts while the limiter is referenced
    table = TargetTable("SR-UKF step, 12-state bench model (medians; peer: FilterPy's UKF)")
    cases = [
        ("Pendulum chain, one Euler step per sample", fx, (jacobian_fx, jacobian_hx)),
        (f"Pendulum chain, {RK4_SUBSTEPS} RK4 substeps per sample", fx_rk4, None),
    ]
    missed = []
    for title, model, jacobians in cases:
        met, (srukf, zs) = run_case(title, model, jacobians, args.steps, args.filterpy_steps, table)
        if met is False:
            missed.append((title, srukf, zs[-1]))
    if table.rows:
        table.print()
    for title, srukf, z in missed:

        def step(filt=srukf, z=z):
            filt.predict()
            filt.update(z)

        print(f"profile of an SR-UKF step ({title}): {profile_top(step, 200)}")


if __name__ == "__main__":
    main()
