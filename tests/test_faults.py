"""Scheduled faults: onsets, streams, effective-deflection parameters and sensor corruption."""

import numpy as np
import pytest

from tether_env.faults import Fault, FaultSchedule

ACTUATORS = ("left", "right", "tension")
SENSORS = {"a": slice(0, 1), "b": slice(1, 4)}


def _schedule(faults, seed=0):
    schedule = FaultSchedule(faults, actuators=ACTUATORS, sensors=SENSORS)
    schedule.reset(np.random.SeedSequence(seed))
    return schedule


def test_drawn_onsets_are_seeded_and_in_range():
    faults = [
        Fault("locked", "left", onset=(10.0, 20.0)),
        Fault("sensor_bias", "a", (0, 5), value=1),
    ]
    first, again, other = _schedule(faults, 1), _schedule(faults, 1), _schedule(faults, 2)
    np.testing.assert_array_equal(first.onsets, again.onsets)
    assert not np.array_equal(first.onsets, other.onsets)
    assert 10 <= first.onsets[0] <= 20 and 0 <= first.onsets[1] <= 5
    draws = np.array([_schedule(faults, s).onsets[0] for s in range(200)])
    assert draws.min() > 10 and draws.max() < 20 and abs(draws.mean() - 15) < 0.6


def test_each_fault_has_its_own_stream():
    lock = Fault("locked", "left", onset=(10.0, 20.0))
    alone = _schedule([lock], 5).onsets[0]
    # Adding a fault after it, or changing the other fault, leaves its onset unchanged.
    with_other = _schedule([lock, Fault("sensor_noise", "b", (0, 30), value=2.0)], 5).onsets[0]
    assert alone == with_other


def test_locked_surface_keeps_its_onset_position_and_clears():
    schedule = _schedule([Fault("locked", "left", onset=2.0, duration=3.0)])
    before = schedule.state(1.98, positions=[0.1, 0.2, 0.3])
    assert before.k.tolist() == [1, 1, 1] and before.b.tolist() == [0, 0, 0]
    at = schedule.state(2.0, positions=[-0.05, 0.2, 0.3])
    later = schedule.state(4.0, positions=[0.4, 0.2, 0.3])
    assert at.k[0] == later.k[0] == 0 and at.b[0] == later.b[0] == -0.05
    assert at.active == (True,)
    cleared = schedule.state(5.0, positions=[0.4, 0.2, 0.3])
    assert cleared.k[0] == 1 and cleared.b[0] == 0 and cleared.active == (False,)


def test_actuator_faults_compose_in_order():
    faults = [
        Fault("loss_of_effectiveness", "right", value=0.5),
        Fault("hard_over", "tension", value=3.0),
        Fault("partial_loss", "left", value=0.3),
        Fault("loss_of_effectiveness", "left", value=0.5),
    ]
    state = _schedule(faults).state(0.0)
    np.testing.assert_allclose(state.k, [0.7 * 0.5, 0.5, 0.0])
    np.testing.assert_allclose(state.b, [0.0, 0.0, 3.0])


def test_wing_damage_parameters():
    state = _schedule([Fault("wing_damage", onset=1.0, value=(0.1, -0.004))]).state(1.5)
    assert state.wing_damage == (0.1, -0.004)


def test_sensor_faults_bias_drift_stuck_dropout():
    faults = [
        Fault("sensor_bias", "a", onset=1.0, value=2.0),
        Fault("sensor_drift", "b", onset=1.0, value=0.5, component=1),
        Fault("sensor_stuck", "b", onset=2.0, component=0),
    ]
    schedule = _schedule(faults)
    y = np.array([1.0, 2.0, 3.0, 4.0])
    fresh = np.array([True, True])
    out, _, valid = schedule.corrupt(y, fresh, 0.5)
    np.testing.assert_array_equal(out, y)
    out, _, _ = schedule.corrupt(y, fresh, 3.0)
    np.testing.assert_allclose(out, [3.0, 2.0, 3.0 + 0.5 * 2.0, 4.0])
    out, _, _ = schedule.corrupt(y + 10, fresh, 4.0)  # component 0 of b is stuck at 2.0
    np.testing.assert_allclose(out, [13.0, 2.0, 13.0 + 1.5, 14.0])
    assert valid.all()

    dropout = _schedule([Fault("sensor_dropout", "b", onset=1.0)])
    dropout.corrupt(y, fresh, 0.0)
    out, fresh_out, valid = dropout.corrupt(y, fresh, 1.0)
    out2, _, _ = dropout.corrupt(y * 3, fresh, 1.5)
    np.testing.assert_array_equal(out2[1:], y[1:])
    assert fresh_out.tolist() == [True, False] and valid.tolist() == [True, False]


def test_sensor_noise_fault_statistics_and_determinism():
    fault = [Fault("sensor_noise", "a", onset=0.0, value=2.0)]
    draws = [_schedule(fault, 4).corrupt(np.zeros(4), [True, True], 0.0)[0][0] for _ in range(2)]
    assert draws[0] == draws[1]
    schedule = _schedule(fault, 4)
    samples = np.array(
        [schedule.corrupt(np.zeros(4), [True, True], t)[0] for t in np.arange(4000) * 0.01]
    )
    assert samples[:, 0].std() == pytest.approx(2.0, rel=0.05)
    np.testing.assert_array_equal(samples[:, 1:], 0.0)
    # A sensor that produced no new sample keeps its noise.
    held = schedule.corrupt(np.zeros(4), [False, True], 40.0)[0][0]
    assert held == samples[-1, 0]


def test_invalid_faults_are_rejected():
    with pytest.raises(ValueError, match="unknown fault kind"):
        Fault("melted", "left")
    with pytest.raises(ValueError, match="needs a value"):
        Fault("hard_over", "left")
    with pytest.raises(ValueError, match="onset"):
        Fault("locked", "left", onset=(5.0, 1.0))
    with pytest.raises(ValueError, match="unknown actuator"):
        FaultSchedule([Fault("locked", "rudder")], actuators=ACTUATORS)
    with pytest.raises(RuntimeError, match="before reset"):
        FaultSchedule([Fault("locked", "left")], actuators=ACTUATORS).state(0.0)
