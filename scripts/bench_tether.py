"""Steps per second of the tether environments beside Gymnasium's Pendulum-v1, same run.

Every environment is built by ``gym.make`` (so with Gymnasium's default wrappers) and driven
through whole episodes; only ``step`` and ``reset`` are timed, in CPU time of this process
(``time.process_time``) so that other jobs on a shared machine inflate the figures less; the
load average is printed with them. The tether environments run
the baseline retrieval feedback (``rigid_tether.retrieval_feedback``), Pendulum-v1 random
actions drawn beforehand. Targets (issue 3): rigid >= 30,000 steps/s, flexible >= 1,000
steps/s at the 0.01 sample and default accuracy (a 2-orbit episode in <= 1.5 s).
"""

import argparse
import os
import time

import gymnasium as gym
import numpy as np

import tether_env  # noqa: F401  (registers the ids)
from controllers.threads import pin_single_thread
from tether_env.physics.rigid_tether import retrieval_feedback

RIGID = "tether_env/RigidTetherRetrieval-v0"
FLEXIBLE = "tether_env/FlexibleTetherRetrieval-v0"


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


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="stepping time per case")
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
        target = f"{1000:8d}" if not kwargs else ""
        name = f"FlexibleTetherRetrieval-v0 ({label})"
        print(f"{name:46s} {rate:10.0f} {rate / peer:15.2f} {target}")
        if not kwargs:
            episode = 1257 / rate
            print(f"  -> a 2-orbit flexible episode (1257 steps): {episode:.2f} s (target 1.5 s)")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
