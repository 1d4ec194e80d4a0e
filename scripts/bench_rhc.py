"""Latency of one receding-horizon decision on the tether environments, kernels vs numpy path.

The paper's retrieval controller (:func:`controllers.tether.tether_rhc`: rigid-rod model,
T = 2, N = 30, Newton, warm-started) drives the rigid and the flexible tether environments
from the same seed. Two copies of each run side by side, stepped in turn so that the shared
machine's load hits both alike: one with the solver's compiled kernels (the default), one on
the numpy path (``use_kernels=False``). A decision is one ``predict`` call (the solve and the
policy's own bookkeeping), timed in wall time; the figure is the median over the decisions of
the run, with the solver's share. Target: median <= 0.5 ms.

Run: ``python scripts/bench_rhc.py``, ``python scripts/bench.py rhc`` or ``make bench``.
"""

import argparse
import time

import gymnasium as gym
import numpy as np

import tether_env  # noqa: F401  (registers the ids)
from controllers.profiling import TargetTable, profile_top
from controllers.threads import pin_single_thread

ENVS = {
    "rigid": "tether_env/RigidTetherRetrieval-v0",
    "flexible": "tether_env/FlexibleTetherRetrieval-v0",
}
TARGET_MS = 0.5


def _controller(env, use_kernels: bool):
    from controllers.tether import tether_rhc

    policy = tether_rhc(env)
    policy.solver_options["use_kernels"] = use_kernels
    return policy


def run(env_id: str, decisions: int, seed: int = 0):
    """Decision latencies (ms) of the kernel and numpy-path controllers, stepped in turn.

    Returns
    -------
    dict
        ``{use_kernels: (decision ms, solver ms)}`` arrays over the decisions; then the kernel
        controller and its last observation (to profile more decisions from there).
    """
    runs = {}
    for use_kernels in (True, False):
        env = gym.make(env_id)
        observation, _ = env.reset(seed=seed)
        runs[use_kernels] = [env, _controller(env, use_kernels), observation, [], True]
    for _ in range(decisions):
        for state in runs.values():
            env, policy, observation, latency, start = state
            began = time.perf_counter()
            action, _ = policy.predict(observation, episode_start=np.array([start]))
            latency.append(time.perf_counter() - began)
            observation, _, terminated, truncated, _ = env.step(action)
            start = terminated or truncated
            if start:
                observation, _ = env.reset()
            state[2], state[4] = observation, start
    out = {}
    for use_kernels, (_env, policy, _, latency, _) in runs.items():
        solver = np.concatenate([log.latency for log in policy.logs])
        out[use_kernels] = (1e3 * np.asarray(latency), 1e3 * solver)
    return out, runs[True][1], runs[True][2]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--decisions", type=int, default=300, help="decisions per environment")
    args = parser.parse_args(argv)
    _limit = pin_single_thread()  # the limit lasts while the limiter is referenced
    table = TargetTable("RHC decision on the tether (median over the run; peer: numpy path)")
    misses = []
    for name, env_id in ENVS.items():
        # A short run first: compiles (or loads from the cache) every kernel on the way.
        run(env_id, 5)
        figures, policy, observation = run(env_id, args.decisions)
        ours, numpy_path = figures[True], figures[False]
        median, solver = float(np.median(ours[0])), float(np.median(ours[1]))
        peer = float(np.median(numpy_path[0]))
        print(
            f"{name:9s} decision ms median {median:.3f} p95 {np.percentile(ours[0], 95):.3f} "
            f"(solver {solver:.3f}, rest of predict {median - solver:.3f}); numpy path "
            f"{peer:.3f} (solver {np.median(numpy_path[1]):.3f}); {len(ours[0])} decisions"
        )
        met = table.add(
            f"{name} tether decision", median, "ms", target=TARGET_MS,
            peer=f"numpy path {peer:.3f} ms", ratio=peer / median, ratio_label="numpy/ours",
        )  # fmt: skip
        if not met:
            misses.append((name, policy, observation))
    table.print()
    for name, policy, observation in misses:
        top = profile_top(lambda p=policy, o=observation: p.predict(o), 100)
        print(f"profile of a {name} decision: {top}")


if __name__ == "__main__":
    main()
