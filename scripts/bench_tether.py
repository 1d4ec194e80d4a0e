"""Steps per second of the tether environments beside Gymnasium's Pendulum-v1, same run.

Every environment is built by ``gym.make`` (so with Gymnasium's default wrappers) and driven
through whole episodes; only ``step`` and ``reset`` are timed, in CPU time of this process
(``time.process_time``) so that other jobs on a shared machine inflate the figures less; the
load average is printed with them. The tether environments run
the baseline retrieval feedback (``rigid_tether.retrieval_feedback``), Pendulum-v1 random
actions drawn beforehand. Targets: rigid >= 30,000 steps/s; flexible >= 8,000 steps/s and
>= 0.15x Pendulum-v1 at the 0.01 sample and default accuracy.

A second table times the flexible tether's compiled integrator against the numpy reference of
the same model (``FlexibleTether(use_kernels=False)``), interleaved in this process so that the
shared machine's load hits both alike: ``advance`` over one 0.01 sample (with the state cost, as
the environment calls it) and the environment's ``step`` with either integrator. Last, the
numba compile time with an empty cache and the first-call latency with the cache filled, each
in a fresh interpreter (``--no-compile`` skips them).
"""

import argparse
import copy
import os
import tempfile
import time

import gymnasium as gym
import numpy as np

import tether_env  # noqa: F401  (registers the ids)
from controllers.profiling import first_call_seconds, interleaved
from controllers.threads import pin_single_thread
from tether_env.physics.rigid_tether import retrieval_feedback

RIGID = "tether_env/RigidTetherRetrieval-v0"
FLEXIBLE = "tether_env/FlexibleTetherRetrieval-v0"
TARGET_FLEXIBLE, TARGET_FLEXIBLE_VS_PENDULUM = 8_000, 0.15
_FIRST_CALL = """
import time
start = time.perf_counter()
from tether_env.physics.flexible_tether import FlexibleTether
model = FlexibleTether()
imported = time.perf_counter()
model.advance(3.0, 0.01, lambda *x: x[0] * x[0])
print(imported - start, time.perf_counter() - imported)
"""


def _single_env_rate(env, policy, seconds: float) -> tuple[float, int]:
    """(steps per second of step+reset, episodes) over about ``seconds`` of stepping."""
    _, info = env.reset(seed=0)
    steps, episodes, busy = 0, 0, 0.0
    while busy < seconds:
        action = policy(env.unwrapped, info)
        start = time.process_time()
        _, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            _, info = env.reset()
            episodes += 1
        busy += time.process_time() - start
        steps += 1
    return steps / busy, episodes


def _feedback(env, info):
    return env.tension_to_action(np.array([retrieval_feedback(*info["state"])]))


def _vector_rate(num_envs: int, seconds: float) -> float:
    envs = gym.make_vec(RIGID, num_envs=num_envs, vectorization_mode="vector_entry_point")
    _, info = envs.reset(seed=0)
    state = info["state"]
    unwrapped = envs.unwrapped
    steps, busy = 0, 0.0
    while busy < seconds:
        u = retrieval_feedback(*state.T, cos=np.cos)
        actions = unwrapped.tension_to_action(u)[:, None]
        start = time.process_time()
        _, _, _, _, info = envs.step(actions)
        busy += time.process_time() - start
        state = info["state"]
        steps += num_envs
    return steps / busy


def _interleaved_cpu(calls, rounds):
    """CPU seconds per call (the tether steps are short: CPU time is steadier than wall)."""
    return interleaved(calls, rounds, clock=time.process_time)


def kernel_table(seconds, peer, compile_times=True):
    """Print the kernel-versus-reference table (see the module docstring)."""
    env = gym.make(FLEXIBLE)
    _, info = env.reset(seed=0)
    tether = env.unwrapped.tether
    models = [copy.deepcopy(tether) for _ in range(2)]  # the env's model, twice
    models[0].use_kernels = False
    hold = models[0].reset_equilibrium(1.0, 0.1, 0.05, -0.1)
    models[1].reset_equilibrium(1.0, 0.1, 0.05, -0.1)
    cost = env.unwrapped.state_cost

    def advance(model):
        return lambda: model.advance(hold, 0.01, cost)  # a bounded libration at hold tension

    def stepper(use_kernels, steps=20):
        def run():
            nonlocal info
            tether.use_kernels = use_kernels  # the env's model, toggled for this run only
            for _ in range(steps):
                _, _, terminated, truncated, info = env.step(_feedback(env.unwrapped, info))
                if terminated or truncated:
                    _, info = env.reset()
            tether.use_kernels = True

        return run

    rounds = max(3, int(seconds * 2))
    advance_times = _interleaved_cpu([advance(models[0]), advance(models[1])], rounds)
    env_times = _interleaved_cpu([stepper(False), stepper(True)], rounds)
    header = f"{'numpy':>10s} {'numba':>10s} {'speed-up':>9s}"
    print(f"\n{'flexible tether (interleaved A/B)':46s} {header}")
    print(
        f"{'advance, one 0.01 sample (us)':46s} {advance_times[0] * 1e6:10.1f} "
        f"{advance_times[1] * 1e6:10.1f} {advance_times[0] / advance_times[1]:9.1f}"
    )
    ref_rate, ker_rate = 20 / env_times[0], 20 / env_times[1]
    print(
        f"{'FlexibleTetherRetrieval-v0 step (steps/s)':46s} {ref_rate:10.0f} {ker_rate:10.0f} "
        f"{ker_rate / ref_rate:9.1f}"
    )
    print(f"{'  vs Pendulum-v1':46s} {ref_rate / peer:10.3f} {ker_rate / peer:10.3f}")
    if compile_times:
        with tempfile.TemporaryDirectory() as cache:
            cold = first_call_seconds(_FIRST_CALL, cache)
            warm = first_call_seconds(_FIRST_CALL, cache)
        print(
            f"numba: first advance compiles in {cold[1]:.2f} s with an empty cache, "
            f"{warm[1] * 1e3:.0f} ms with it filled (import + model construction {warm[0]:.2f} s)"
        )


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="stepping time per case")
    parser.add_argument("--no-compile", action="store_true", help="skip the compile timings")
    args = parser.parse_args(argv)
    _limit = pin_single_thread()  # the limit lasts while the limiter is referenced

    pendulum = gym.make("Pendulum-v1")
    pendulum_actions = np.random.default_rng(0).uniform(-2, 2, (4096, 1)).astype(np.float32)
    counter = iter(range(10**9))
    peer, _ = _single_env_rate(
        pendulum, lambda env, info: pendulum_actions[next(counter) % 4096], args.seconds
    )
    print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print(f"{'environment':46s} {'steps/s':>10s} {'vs Pendulum-v1':>15s} {'target':>8s}")
    print(f"{'Pendulum-v1 (peer, gym.make)':46s} {peer:10.0f} {1.0:15.2f}")
    rigid, _ = _single_env_rate(gym.make(RIGID), _feedback, args.seconds)
    print(f"{'RigidTetherRetrieval-v0 (single)':46s} {rigid:10.0f} {rigid / peer:15.2f} {30000:8d}")
    for num_envs in (16, 256):
        rate = _vector_rate(num_envs, args.seconds)
        name = f"RigidTetherRetrieval-v0 (vector, {num_envs} envs)"
        print(f"{name:46s} {rate:10.0f} {rate / peer:15.2f}")
    for label, kwargs in (
        ("verlet, 5 beads (default)", {}),
        ("rk4, 5 beads", {"integrator": "rk4"}),
        ("verlet, 20 beads", {"n_beads": 20}),
    ):
        rate, _ = _single_env_rate(gym.make(FLEXIBLE, **kwargs), _feedback, args.seconds)
        target = f"{TARGET_FLEXIBLE:8d}" if not kwargs else ""
        name = f"FlexibleTetherRetrieval-v0 ({label})"
        print(f"{name:46s} {rate:10.0f} {rate / peer:15.2f} {target}")
        if not kwargs:
            episode = 1257 / rate
            print(f"  -> a 2-orbit flexible episode (1257 steps): {episode:.2f} s")
            verdict = "met" if rate >= TARGET_FLEXIBLE else "NOT met"
            peer_verdict = "met" if rate >= TARGET_FLEXIBLE_VS_PENDULUM * peer else "NOT met"
            print(
                f"  target: >= {TARGET_FLEXIBLE:,} steps/s: {verdict} "
                f"({rate / TARGET_FLEXIBLE:.2f}x); >= {TARGET_FLEXIBLE_VS_PENDULUM:g}x "
                f"Pendulum-v1: {peer_verdict} ({rate / peer:.3f}x)"
            )
    kernel_table(args.seconds, peer, compile_times=not args.no_compile)
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
