"""The F-15 environment's compiled per-step kernels against their numpy references: the cost
and envelope kernel against ``_cost`` / ``_envelope_exceeded``, the sensor bank's kernel
against :class:`SensorSuite` (one environment at a time, in Python)."""

import numpy as np
import pytest

from tether_env.envs.f15_fault import _cost, _envelope_exceeded
from tether_env.envs.f15_fault_kernels import REASONS, cost_and_envelope
from tether_env.sensors import Sensor, SensorBank, SensorSuite

pytest.importorskip("jsbsim")  # the aircraft data ships with the jsbsim package
_DEG = np.pi / 180.0


@pytest.fixture(scope="module")
def env():
    from tether_env.envs.f15_fault import F15FaultEnv

    return F15FaultEnv()


def _rows(rng, n):
    """States, truths, actions and commands spread over and beyond the envelope."""
    x = rng.normal(size=(n, 19)) * rng.choice([1e-3, 1.0, 1e3], size=(n, 19))
    x[:, 2] = rng.uniform(17_000.0, 21_000.0, n)
    y = rng.normal(size=(n, 13))
    y[:, 1] = rng.uniform(-15, 35, n) * _DEG
    y[:, 6] = rng.uniform(-90, 90, n) * _DEG
    y[:, 7] = rng.uniform(-60, 60, n) * _DEG
    y[:, 0] = rng.uniform(600.0, 900.0, n)
    x[::17, 5] = np.nan
    x[::23, 11] = np.inf
    actions = rng.uniform(-1.0, 1.0, (n, 4))
    commands = np.column_stack(
        [rng.normal(size=n) * 0.1, rng.normal(size=n) * 0.1, np.full(n, 2e4), np.full(n, 780.0)]
    )
    return x, y, actions, commands


def test_cost_and_envelope_are_the_references_bit_for_bit(env):
    x, y, actions, commands = _rows(np.random.default_rng(0), 2000)
    constants = env._step_constants.kernel_constants
    cost = np.empty(len(x))
    codes = np.empty(len(x), dtype=np.int64)
    cost_and_envelope(x, y, actions, commands, constants, cost, codes)
    expected = _cost(y, x, actions, commands, env.action_trim)
    finite = np.isfinite(expected)
    np.testing.assert_array_equal(cost[finite], expected[finite])
    assert np.array_equal(np.isnan(cost), np.isnan(expected))
    reasons = _envelope_exceeded(y, x, env.config["altitude_ft"] - 2000.0)
    assert [REASONS[c] for c in codes] == reasons.tolist()
    assert set(reasons.tolist()) == set(REASONS)  # every reason occurs in this sample
    # A row on its own gives what it gives in the batch.
    for k in range(0, len(x), 97):
        one, code = np.empty(1), np.empty(1, dtype=np.int64)
        cost_and_envelope(x[k : k + 1], y[k : k + 1], actions[k : k + 1], commands[k : k + 1],
                          constants, one, code)  # fmt: skip
        assert one.tobytes() == cost[k : k + 1].tobytes() and code[0] == codes[k]


def test_sensor_bank_kernel_draws_what_suites_draw_with_rates_and_bias():
    sensors = (
        Sensor("a", 2, noise_std=(0.5, 2.0), bias=(1.0, -3.0)),
        Sensor("b", 1, noise_std=0.1, rate_hz=10.0),
        Sensor("c", 3, noise_std=1.0, bias=0.25, rate_hz=20.0),
    )
    bank = SensorBank(sensors, num_envs=2, block=5)  # small block: refills happen
    suites = [SensorSuite(sensors) for _ in range(2)]
    for i in range(2):
        bank.reset(i, np.random.SeedSequence(10 + i))
        suites[i].reset(np.random.SeedSequence(10 + i))
    rng = np.random.default_rng(1)
    for k in range(60):
        truth = rng.normal(size=(2, 6))
        envs = [0, 1] if k % 3 else [1, 0]
        measured = bank.measure_rows(truth[envs], np.full(2, 0.02 * k), envs)
        for j, env in enumerate(envs):
            single = {"a": truth[env, :2], "b": truth[env, 2], "c": truth[env, 3:]}
            np.testing.assert_array_equal(measured[j], suites[env].measure(single, 0.02 * k))
            np.testing.assert_array_equal(bank.fresh[env], suites[env].fresh)
