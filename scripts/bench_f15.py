"""Benchmark tether_env/F15Fault-v0: env steps per second, single and batched over 64 envs,
beside JSBSim's f15 stepping speed measured in the same run.

One env step is 0.02 s of flight (two RK4 steps of 0.01 s plus sensors, faults, reward);
one JSBSim step is 1/120 s. Both figures are also given as simulated seconds per wall second.
Targets (issue 6): >= 5,000 steps/s single, >= 50,000 env-steps/s batched.
"""

import argparse
import time

import numpy as np

from controllers.threads import pin_single_thread

TARGET_SINGLE, TARGET_BATCHED = 5_000.0, 50_000.0


def _rate(run, minimum_seconds):
    """Calls per second of run() (which returns how many steps it did), best of 3 repeats."""
    best = 0.0
    for _ in range(3):
        start, steps = time.perf_counter(), 0
        while time.perf_counter() - start < minimum_seconds / 3:
            steps += run()
        best = max(best, steps / (time.perf_counter() - start))
    return best


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=6.0, help="wall time per figure")
    parser.add_argument("--num-envs", type=int, default=64)
    args = parser.parse_args(argv)
    _limit = pin_single_thread()  # the limit lasts while the limiter is referenced

    import gymnasium as gym

    import tether_env  # noqa: F401

    env = gym.make("tether_env/F15Fault-v0").unwrapped
    env.reset(seed=0)
    action = env.action_trim.astype(np.float32)

    def single():
        for _ in range(50):
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        return 50

    vec = gym.make_vec(
        "tether_env/F15Fault-v0", num_envs=args.num_envs, vectorization_mode="vector_entry_point"
    )
    vec.reset(seed=0)
    actions = np.tile(action, (args.num_envs, 1))

    def batched():
        vec.step(actions)
        return args.num_envs

    single_rate = _rate(single, args.seconds)
    batched_rate = _rate(batched, args.seconds)

    try:
        import jsbsim  # noqa: F401
    except ImportError:  # the ratios print as nan: there is no peer to measure
        jsbsim_rate, jsbsim_dt = float("nan"), float("nan")
    else:
        from tether_env.envs.f15_jsbsim import load_f15, trim_level

        fdm = trim_level(load_f15(integrator=None), 20_000.0, airspeed_fps=780.0)

        def jsbsim_steps():
            for _ in range(200):
                fdm.run()
            return 200

        jsbsim_rate = _rate(jsbsim_steps, args.seconds)
        jsbsim_dt = fdm.get_delta_t()

    print(f"{'':34s}{'steps/s':>12s}{'sim s / wall s':>16s}{'vs JSBSim (sim s)':>20s}")
    jsbsim_sim = jsbsim_rate * jsbsim_dt
    for name, rate in (
        ("F15Fault-v0 single env", single_rate),
        (f"F15Fault-v0 batched x{args.num_envs} (env-steps)", batched_rate),
    ):
        sim = rate * env.dt
        print(f"{name:34s}{rate:12,.0f}{sim:16,.1f}{sim / jsbsim_sim:20.3f}")
    print(
        f"{'JSBSim f15 (1 aircraft, 120 Hz)':34s}{jsbsim_rate:12,.0f}{jsbsim_sim:16,.1f}{1.0:20.3f}"
    )
    for name, rate, target in (
        ("single", single_rate, TARGET_SINGLE),
        ("batched", batched_rate, TARGET_BATCHED),
    ):
        verdict = "met" if rate >= target else "NOT met"
        print(f"target {name}: >= {target:,.0f} steps/s: {verdict} ({rate / target:.2f}x)")
    vec.close()
    env.close()


if __name__ == "__main__":
    main()
