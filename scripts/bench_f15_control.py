"""Latency of the F-15's filter and controller: the SR-UKF step and the ``rhc+filter`` decision.

On ``tether_env/F15Fault-v0`` (full sensors, 50 Hz, the left stabilator locking mid-run), the
head-to-head benchmark's ``rhc+filter`` policy (``FaultAdaptiveRHC`` on the linear model with
the fault estimate, behind ``FilterInTheLoop`` with the SR-UKF of ``srukf_factory``; built by
the benchmark's F-15 family) flies one episode; a decision is one ``predict`` call (filter
step + solve + bookkeeping), timed in wall time. Then the SR-UKF and our EKF on the same
20-state estimation model (16 flight states and 4 fault parameters) run the episode's
(action, measurement) sequence, stepped in turn so that the shared machine's load hits both
alike: one step is ``predict(action)`` + ``update(measurement)``. Figures are medians over the
steps. Targets: decision <= 2 ms; SR-UKF step <= 0.8 ms and within 1.5x of the EKF.

Run: ``python scripts/bench_f15_control.py``, ``python scripts/bench.py f15_control`` or
``make bench``.
"""

import argparse
import time

import numpy as np

from controllers.profiling import TargetTable, profile_top
from controllers.threads import pin_single_thread

TARGET_DECISION_MS = 2.0
TARGET_SRUKF_MS, TARGET_SRUKF_VS_EKF = 0.8, 1.5
FAULT = "locked"


def _policy_and_env(episode_time: float, onset: float):
    """The benchmark's ``rhc+filter`` policy on the F-15 and the measured environment."""
    import agents.benchmark as bench
    from tether_env.scenarios import f15_scenario

    kwargs = f15_scenario(FAULT, episode_time, onset).env_kwargs
    family = bench.family_of(bench.F15_ID)
    env = family.make_env(bench.F15_ID, kwargs, True)
    policy = bench.build_policy(bench.PolicySpec("adaptive_rhc", "rhc+filter"), env)
    return policy, env


def fly(episode_time: float, onset: float, seed: int = 0):
    """One episode of ``rhc+filter``.

    Returns
    -------
    decision_ms, solver_ms : ndarray
        Wall time of every ``predict`` and of its solve.
    sequence : list of (action, measurement)
        The action applied and the measurement that followed it (the filters' inputs).
    first : ndarray
        The first measurement.
    policy, observation, env
        The policy, the last observation (to profile more decisions from there) and the
        environment.
    """
    policy, env = _policy_and_env(episode_time, onset)
    observation, _ = env.reset(seed=seed)
    first, sequence, decision = observation.copy(), [], []
    start, done = True, False
    while not done:
        began = time.perf_counter()
        action, _ = policy.predict(observation, episode_start=np.array([start]))
        decision.append(time.perf_counter() - began)
        observation, _, terminated, truncated, _ = env.step(action)
        sequence.append((np.array(action, copy=True), observation.copy()))
        start, done = False, terminated or truncated
    solver = np.concatenate([log.latency for log in policy.policy.logs])
    return 1e3 * np.array(decision), 1e3 * solver, sequence, first, policy, observation, env


def filter_steps(env_unwrapped, sequence, first):
    """Per-step wall time (ms) of the SR-UKF and the EKF on ``sequence``, stepped in turn."""
    from controllers.f15 import F15EstimationModel
    from controllers.in_the_loop import advance_filter

    model = F15EstimationModel(
        env_unwrapped.plant,
        env_unwrapped.config["sensors"],
        env_unwrapped.trim,
        dt=env_unwrapped.dt,
        action_input=True,
    )
    filters, makers, times = {}, {}, {}
    for kind in ("srukf", "ekf"):
        makers[kind] = lambda k=kind: model.make_filter(k)
        filters[kind] = makers[kind]()
        filters[kind].update(first)
        times[kind] = []
    for action, z in sequence:
        for kind in filters:
            began = time.perf_counter()
            filters[kind] = advance_filter(filters[kind], makers[kind], action, z)
            times[kind].append(time.perf_counter() - began)
    restarts = {kind: f.stats.restarts for kind, f in filters.items()}
    return {kind: 1e3 * np.array(t) for kind, t in times.items()}, filters, restarts


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episode-time", type=float, default=6.0, help="seconds flown")
    parser.add_argument("--onset", type=float, default=3.0, help="fault onset (s)")
    args = parser.parse_args(argv)
    _limit = pin_single_thread()  # the limit lasts while the limiter is referenced

    fly(0.2, 0.1)  # compiles (or loads from the cache) every kernel on the way
    flown = fly(args.episode_time, args.onset)
    decision, solver, sequence, first, policy, observation, env = flown
    steps, filters, restarts = filter_steps(env.unwrapped, sequence, first)
    skip = min(10, len(decision) // 10)  # the first decisions build the model and its grid
    median = float(np.median(decision[skip:]))
    solve = float(np.median(solver[skip:]))
    srukf, ekf = (float(np.median(steps[k][skip:])) for k in ("srukf", "ekf"))
    print(
        f"rhc+filter decision ms median {median:.3f} p95 {np.percentile(decision[skip:], 95):.3f}"
        f" (solve {solve:.3f}); {len(decision)} decisions, fault {FAULT!r} at {args.onset:g} s"
    )
    print(
        f"filter step ms median: SR-UKF {srukf:.3f} (p95 {np.percentile(steps['srukf'], 95):.3f}),"
        f" EKF {ekf:.3f} (p95 {np.percentile(steps['ekf'], 95):.3f}); restarts {restarts}"
    )
    table = TargetTable("F-15 filter and controller (medians over the run)")
    decision_met = table.add(
        "rhc+filter decision", median, "ms", target=TARGET_DECISION_MS,
        peer=f"its solve {solve:.3f} ms",
    )  # fmt: skip
    srukf_met = table.add(
        "SR-UKF step, 20 states", srukf, "ms", target=TARGET_SRUKF_MS, peer=f"EKF {ekf:.3f} ms",
        ratio=ekf / srukf, ratio_target=1.0 / TARGET_SRUKF_VS_EKF, ratio_label="EKF/SR-UKF",
    )  # fmt: skip
    table.print()
    if not decision_met:
        top = profile_top(lambda: policy.predict(observation), 50)
        print(f"profile of a decision: {top}")
    if not srukf_met:
        action, z = sequence[-1]
        filt = filters["srukf"]

        def step():
            filt.predict(action)
            filt.update(z)

        print(f"profile of an SR-UKF step: {profile_top(step, 50)}")


if __name__ == "__main__":
    main()
