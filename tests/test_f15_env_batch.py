"""F15Fault-v0 episodes: the batched environment against single environments, bit for bit,
and the compiled plant against the numpy reference plant."""

import gymnasium as gym
import numpy as np
import pytest

from tether_env.envs.f15_fault import F15FaultEnv
from tether_env.envs.f15_fault_vector import F15FaultVectorEnv, _stack_infos
from tether_env.envs.validation import ResetNeeded
from tether_env.physics.f15 import F15Plant

pytest.importorskip("jsbsim")  # the aircraft data ships with the jsbsim package

FAULTS = [
    {"kind": "locked", "target": "stabilator_left", "onset": (0.1, 0.6)},
    {"kind": "sensor_noise", "target": "attitude", "onset": (0.0, 0.3), "value": 0.01},
    {"kind": "sensor_dropout", "target": "body_rates", "onset": 0.3, "duration": 0.5},
    {"kind": "sensor_bias", "target": "airspeed", "onset": 0.2, "value": 3.0},
    {"kind": "sensor_stuck", "target": "altitude", "onset": 0.5, "duration": 0.6},
]


def _assert_same(a, b, path="info"):
    """Equal structure, types, dtypes and bits (nan equal to nan)."""
    assert type(a) is type(b), path
    if isinstance(a, dict):
        assert list(a) == list(b), path
        for key in a:
            _assert_same(a[key], b[key], f"{path}/{key}")
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), path
        for i, (u, v) in enumerate(zip(a, b, strict=True)):
            _assert_same(u, v, f"{path}[{i}]")
    elif isinstance(a, np.ndarray) and a.dtype == object:
        assert a.shape == b.shape, path
        for i, (u, v) in enumerate(zip(a, b, strict=True)):
            _assert_same(u, v, f"{path}[{i}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, path
        assert a.tobytes() == b.tobytes(), path
    elif isinstance(a, float):
        assert a == b or (a != a and b != b), path
    else:
        assert a == b, path


def _single_next_step(env, action, done):
    """What a sub-environment of the batched env returns, from a single env (next-step
    autoreset: the call after the end resets and returns zero reward)."""
    if done:
        obs, info = env.reset()
        return obs, 0.0, False, False, info
    return env.step(action)


@pytest.mark.parametrize("sensors", ["full", "degraded"])
def test_batched_env_is_four_single_envs_bit_for_bit(sensors):
    kwargs = {"faults": FAULTS, "sensors": sensors, "episode_time": 1.5}
    n, steps, seed = 4, 100, 21
    vec = F15FaultVectorEnv(n, **kwargs)
    singles = [F15FaultEnv(**kwargs) for _ in range(n)]
    rng = np.random.default_rng(5)
    actions = vec.envs[0].action_trim + rng.uniform(-0.3, 0.3, (steps, n, 4))
    actions[:, 1, 1] += 0.9  # sub-env 1 rolls hard: it loses control and autoresets
    obs, infos = vec.reset(seed=seed)
    first = [env.reset(seed=seed + i) for i, env in enumerate(singles)]
    np.testing.assert_array_equal(obs, np.array([o for o, _ in first]))
    _assert_same(infos, _stack_infos([info for _, info in first]))
    done = np.zeros(n, dtype=bool)
    ended = 0
    for k in range(steps):
        obs, rewards, terminated, truncated, infos = vec.step(actions[k])
        results = [_single_next_step(env, actions[k, i], done[i]) for i, env in enumerate(singles)]
        assert obs.tobytes() == np.array([r[0] for r in results]).tobytes()
        assert rewards.tobytes() == np.array([r[1] for r in results]).tobytes()
        assert terminated.tolist() == [r[2] for r in results]
        assert truncated.tolist() == [r[3] for r in results]
        _assert_same(infos, _stack_infos([r[4] for r in results]))
        done = terminated | truncated
        ended += int(done.sum())
    assert ended >= 3  # crashes and truncations: autoreset and mixed steps were exercised


def test_compiled_plant_episode_follows_the_numpy_plant():
    """The kernels evaluate the model to a few units in the last place (their
    transcendental functions may round differently from numpy's), so over one second of
    flight the trajectories stay within ~1e-9 relative while every random draw, fault time and
    termination is the same."""
    kwargs = {"faults": FAULTS[:2], "sensors": "full", "episode_time": 1.0}
    compiled = F15FaultEnv(**kwargs)
    reference = F15FaultEnv(plant=F15Plant(use_kernels=False), **kwargs)
    actions = compiled.action_trim + np.random.default_rng(2).uniform(-0.2, 0.2, (50, 4))
    a, info_a = compiled.reset(seed=4)
    b, info_b = reference.reset(seed=4)
    np.testing.assert_allclose(a, b, rtol=1e-12)
    for action in actions:
        a, ra, ta, ua, info_a = compiled.step(action)
        b, rb, tb, ub, info_b = reference.step(action)
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(info_a["state"], info_b["state"], rtol=1e-9, atol=1e-12)
        assert ra == pytest.approx(rb, rel=1e-7, abs=1e-12)
        assert (ta, ua) == (tb, ub)
        assert info_a["fault"] == info_b["fault"]
        assert info_a["sensor_valid"].tolist() == info_b["sensor_valid"].tolist()
    assert ta and info_a["termination_reason"] == "episode_end"  # the whole episode compared


def test_registered_vector_entry_point_is_the_batched_env():
    vec = gym.make_vec(
        "tether_env/F15Fault-v0", num_envs=2, vectorization_mode="vector_entry_point"
    )
    assert isinstance(vec.unwrapped, F15FaultVectorEnv)
    vec.close()


def test_a_partial_reset_restarts_only_the_masked_aircraft():
    """Gymnasium's partial reset: the masked sub-environments start the episode a full reset
    with the same seed would start, and the others fly on as if nothing had happened."""
    n, kwargs = 3, {"episode_time": 0.2}
    vec = F15FaultVectorEnv(n, **kwargs)
    reference = F15FaultVectorEnv(n, **kwargs)
    first, _ = vec.reset(seed=5)
    reference.reset(seed=5)
    actions = np.zeros((n, 4))
    for _ in range(3):
        vec.step(actions)
        after, *_ = reference.step(actions)
    mask = np.array([False, True, False])
    observations, infos = vec.reset(seed=5, options={"reset_mask": mask})
    np.testing.assert_array_equal(observations[1], first[1])
    np.testing.assert_array_equal(observations[[0, 2]], after[[0, 2]])
    assert infos["_time"].tolist() == [False, True, False] and infos["time"][1] == 0.0
    # Rows 0 and 2 go on exactly as in the reference; row 1 replays its first steps.
    replay = F15FaultVectorEnv(n, **kwargs)
    replay.reset(seed=5)
    for _ in range(4):
        got, rewards, terminated, truncated, _ = vec.step(actions)
        expected, expected_rewards, *_ = reference.step(actions)
        np.testing.assert_array_equal(got[[0, 2]], expected[[0, 2]])
        np.testing.assert_array_equal(rewards[[0, 2]], expected_rewards[[0, 2]])
        fresh, fresh_rewards, *_ = replay.step(actions)
        np.testing.assert_array_equal(got[1], fresh[1])
        assert rewards[1] == fresh_rewards[1]
    with pytest.raises(ValueError, match="reset_mask"):
        vec.reset(options={"reset_mask": np.zeros(n, dtype=bool)})
    with pytest.raises(TypeError, match="reset_mask"):
        vec.reset(options={"reset_mask": [True, False, False]})
    with pytest.raises(ResetNeeded, match="partial reset"):
        F15FaultVectorEnv(n, **kwargs).reset(options={"reset_mask": mask})
