"""F-15 sensor suites and the batched sensor bank against SensorSuite itself."""

import numpy as np

from tether_env.physics.f15_sensors import DEGRADED_SUITE, FULL_SUITE, sensor_layout
from tether_env.sensors import SensorBank, SensorSuite


def _truth(rng, n):
    return {s.name: rng.normal(size=(n, s.size)) for s in FULL_SUITE}


def test_sensor_bank_draws_what_sensor_suites_draw():
    rng = np.random.default_rng(0)
    seeds = (4, 5, 6)
    for sensors in (FULL_SUITE, DEGRADED_SUITE):
        bank = SensorBank(sensors, num_envs=3, block=7)  # small block: refills happen
        suites = [SensorSuite(sensors) for _ in seeds]
        for i, (suite, seed) in enumerate(zip(suites, seeds, strict=True)):
            # Fresh SeedSequences: spawn() advances the one it is called on.
            bank.reset(i, np.random.SeedSequence(seed))
            suite.reset(np.random.SeedSequence(seed))
        for k in range(40):
            truth = _truth(rng, 3)
            t = 0.02 * k
            # Environment 1 is measured on its own at odd steps: partial batches stay aligned.
            envs = [0, 1, 2] if k % 2 == 0 else [1]
            rows = {name: value[envs] for name, value in truth.items()}
            measured = bank.measure(rows, np.full(len(envs), t), envs)
            for j, env in enumerate(envs):
                single = {name: value[env] for name, value in truth.items()}
                expected = suites[env].measure(single, t)
                np.testing.assert_array_equal(measured[j], expected)
                np.testing.assert_array_equal(bank.fresh[env], suites[env].fresh)


def test_suites_and_layout():
    assert sum(s.size for s in FULL_SUITE) == 13
    assert {s.name for s in DEGRADED_SUITE} == {"airspeed", "body_rates", "attitude", "altitude"}
    assert all(s.rate_hz == 10.0 for s in DEGRADED_SUITE)
    layout = sensor_layout(FULL_SUITE)
    assert layout["specific_force"] == slice(10, 13)
