"""Benchmark tether_env/F15Fault-v0: env steps per second, single and batched over 64 envs,
beside JSBSim's f15 stepping speed measured in the same run.

One env step is 0.02 s of flight (two RK4 steps of 0.01 s plus sensors, faults, reward);
one JSBSim step is 1/120 s. Both figures are also given as simulated seconds per wall second.
Targets: >= 10,000 steps/s single (>= 0.1x JSBSim's steps/s), >= 100,000 env-steps/s batched
(>= 1x JSBSim single).

A second table times the plant's compiled kernels against the numpy reference of the same
model (``F15Plant(use_kernels=False)``), interleaved in this process so that the shared
machine's load hits both alike: the model ``f`` on one row, the plant part of one env step
(two RK4 steps and the measurement function) on one row and on 64, and the env's ``step`` with
either plant. Last, the numba compile time with an empty cache and the first-call latency
with the cache filled, each in a fresh interpreter (``--no-compile`` skips them).
"""

import argparse
import tempfile
import time

import numpy as np

from controllers.profiling import first_call_seconds, interleaved
from controllers.threads import pin_single_thread

TARGET_SINGLE, TARGET_BATCHED = 10_000.0, 100_000.0
TARGET_SINGLE_VS_JSBSIM, TARGET_BATCHED_VS_JSBSIM = 0.1, 1.0
_FIRST_CALL = """
import time
start = time.perf_counter()
import numpy as np
from tether_env.physics.f15 import F15Plant
plant = F15Plant()
imported = time.perf_counter()
x, u = plant.level_state(20_000.0, 780.0, 0.04, -0.03, 0.7)
plant.f(x, u)
plant.advance(x, u, steps=2)
plant.outputs(x, u)
print(imported - start, time.perf_counter() - imported)
"""


def _rate(run, minimum_seconds):
    """Calls per second of run() (which returns how many steps it did), best of 3 repeats."""
    best = 0.0
    for _ in range(3):
        start, steps = time.perf_counter(), 0
        while time.perf_counter() - start < minimum_seconds / 3:
            steps += run()
        best = max(best, steps / (time.perf_counter() - start))
    return best


def _plant_step(plant, x, u, p):
    """The plant part of one env step as the env calls it: two RK4 steps, then h."""

    def run():
        x2 = plant.step(plant.step(x, u, p, 0.01), u, p, 0.01)
        plant.h(x2, u, p)

    return run


def kernel_table(env, num_envs, seconds, compile_times=True):
    """Print the kernel-versus-reference table (see the module docstring)."""
    from tether_env.physics.f15 import F15Plant

    kernel = env.plant
    reference = F15Plant(kernel.params, kernel.data, use_kernels=False)
    one = (env.trim.x, env.trim.u, kernel.nominal_parameters)
    batch = tuple(np.tile(a, (num_envs, 1)) for a in one)
    rounds = max(3, int(seconds))
    rows = [("f, 1 row", *interleaved([lambda: reference.f(*one), lambda: kernel.f(*one)], rounds))]
    for name, args in (("2 RK4 + h, 1 row", one), (f"2 RK4 + h, x{num_envs}", batch)):
        times = interleaved(
            [
                _plant_step(reference, *args),
                _plant_step(kernel, *args),
                lambda args=args: kernel.advance(*args, dt=0.01, steps=2),
            ],
            rounds,
        )
        rows.append((name, *times))

    action = env.action_trim.astype(np.float32)

    def stepper(use_kernels, steps=20):
        def run():
            kernel.use_kernels = use_kernels  # the env's plant, toggled for this run only
            for _ in range(steps):
                _, _, terminated, truncated, _ = env.step(action)
                if terminated or truncated:
                    env.reset()
            kernel.use_kernels = True

        return run

    env_times = interleaved([stepper(False), stepper(True)], rounds)
    print(
        f"\n{'plant (interleaved A/B)':34s}{'numpy us':>12s}{'numba us':>12s}{'speed-up':>10s}"
        f"{'fused us':>11s}"
    )
    for name, ref_t, ker_t, *fused_t in rows:
        fused = f"{fused_t[0] * 1e6:11.1f}" if fused_t else ""
        print(f"{name:34s}{ref_t * 1e6:12.1f}{ker_t * 1e6:12.1f}{ref_t / ker_t:10.1f}{fused}")
    ref_rate, ker_rate = 20 / env_times[0], 20 / env_times[1]
    print(
        f"{'F15Fault-v0 env.step (steps/s)':34s}{ref_rate:12,.0f}{ker_rate:12,.0f}"
        f"{ker_rate / ref_rate:10.1f}"
    )
    if compile_times:
        with tempfile.TemporaryDirectory() as cache:
            cold = first_call_seconds(_FIRST_CALL, cache)
            warm = first_call_seconds(_FIRST_CALL, cache)
        print(
            f"numba: first calls compile in {cold[1]:.2f} s with an empty cache, "
            f"{warm[1] * 1e3:.0f} ms with it filled (import + plant construction {warm[0]:.2f} s)"
        )


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=6.0, help="wall time per figure")
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument("--no-compile", action="store_true", help="skip the compile timings")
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

    header = f"{'':34s}{'steps/s':>12s}{'sim s / wall s':>16s}{'vs JSBSim (sim s)':>20s}"
    print(f"{header}{'vs JSBSim (steps)':>19s}")
    jsbsim_sim = jsbsim_rate * jsbsim_dt
    for name, rate in (
        ("F15Fault-v0 single env", single_rate),
        (f"F15Fault-v0 batched x{args.num_envs} (env-steps)", batched_rate),
    ):
        sim = rate * env.dt
        print(
            f"{name:34s}{rate:12,.0f}{sim:16,.1f}{sim / jsbsim_sim:20.3f}{rate / jsbsim_rate:19.3f}"
        )
    print(
        f"{'JSBSim f15 (1 aircraft, 120 Hz)':34s}{jsbsim_rate:12,.0f}{jsbsim_sim:16,.1f}"
        f"{1.0:20.3f}{1.0:19.3f}"
    )
    for name, rate, target, peer_target in (
        ("single", single_rate, TARGET_SINGLE, TARGET_SINGLE_VS_JSBSIM),
        ("batched", batched_rate, TARGET_BATCHED, TARGET_BATCHED_VS_JSBSIM),
    ):
        verdict = "met" if rate >= target else "NOT met"
        peer_verdict = "met" if rate >= peer_target * jsbsim_rate else "NOT met"
        print(
            f"target {name}: >= {target:,.0f} steps/s: {verdict} ({rate / target:.2f}x); "
            f">= {peer_target:g}x JSBSim's steps/s: {peer_verdict} ({rate / jsbsim_rate:.3f}x)"
        )
    env.reset(seed=0)
    kernel_table(env, args.num_envs, args.seconds, compile_times=not args.no_compile)
    vec.close()
    env.close()


if __name__ == "__main__":
    main()
