"""tether_env/F15Fault-v0: Gymnasium contract, seeding, faults in the loop, batched version."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import tether_env  # noqa: F401  (registers the ids)
from tether_env.envs.f15_fault import F15FaultEnv, action_to_command, command_to_action
from tether_env.physics.f15_sensors import FULL_SUITE
from tether_env.sensors import Sensor

pytest.importorskip("jsbsim")  # the aircraft data ships with the jsbsim package
ENV_ID = "tether_env/F15Fault-v0"


@pytest.fixture(scope="module")
def env():
    env = gym.make(ENV_ID).unwrapped
    yield env
    env.close()


def _roll_out(env, n, seed, actions=None, options=None):
    obs, info = env.reset(seed=seed, options=options)
    observations, rewards, infos = [obs], [], [info]
    for k in range(n):
        a = env.action_trim if actions is None else actions[k]
        obs, reward, terminated, truncated, info = env.step(a)
        observations.append(obs)
        rewards.append(reward)
        infos.append(info)
        if terminated or truncated:
            break
    return np.array(observations), np.array(rewards), infos


@pytest.mark.parametrize("kwargs", [{}, {"observation": "state"}, {"sensors": "degraded"}])
def test_check_env_passes_without_warnings(kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(ENV_ID, render_mode="rgb_array", **kwargs)
        check_env(env.unwrapped)
        env.close()


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_actions_raise(env, bad):
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([0.0, bad, 0.0, 0.0]))


def test_reset_with_seed_is_deterministic(env):
    actions = np.random.default_rng(0).uniform(-0.05, 0.05, (20, 4)) + env.action_trim
    obs_a, rew_a, info_a = _roll_out(env, 20, seed=7, actions=actions)
    obs_b, rew_b, info_b = _roll_out(env, 20, seed=7, actions=actions)
    obs_c, _, info_c = _roll_out(env, 20, seed=8, actions=actions)
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(rew_a, rew_b)
    assert info_a[0]["fault"]["faults"][0]["onset"] == info_b[0]["fault"]["faults"][0]["onset"]
    assert info_a[0]["fault"]["faults"][0]["onset"] != info_c[0]["fault"]["faults"][0]["onset"]
    assert not np.array_equal(obs_a, obs_c)


def test_action_mapping_round_trip(env):
    actions = np.random.default_rng(1).uniform(-1, 1, (50, 4))
    commands = action_to_command(actions, env.plant)
    np.testing.assert_allclose(command_to_action(commands, env.plant), actions, atol=1e-14)
    limits = action_to_command(np.array([[-1, -1, -1, -1], [1, 1, 1, 1]]), env.plant)
    np.testing.assert_allclose(limits[0, :4], env.plant.surface_min)
    np.testing.assert_allclose(limits[1, :4], env.plant.surface_max)
    assert limits[:, 4].tolist() == [0.0, 1.0]


def test_locked_stabilator_stays_locked_and_info_reports_it_from_onset():
    env = F15FaultEnv(faults=[{"kind": "locked", "target": "stabilator_left", "onset": 0.5}])
    obs, info = env.reset(seed=3)
    assert info["fault"]["k"]["stabilator_left"] == 1.0
    rng = np.random.default_rng(0)
    lock_position, onset_step = None, None
    for k in range(60):
        action = env.action_trim + np.array([rng.uniform(-0.1, 0.1), 0.0, 0.0, 0.0])
        _, _, _, _, info = env.step(action)
        active = info["fault"]["faults"][0]["active"]
        assert active == (info["time"] >= 0.5 - 1e-12)
        if active and onset_step is None:
            onset_step, lock_position = k, info["state"][15]
            assert info["fault"]["k"]["stabilator_left"] == 0.0
            assert info["fault"]["b"]["stabilator_left"] == lock_position
        if active:
            assert info["state"][15] == lock_position
    assert onset_step == 24  # the observation at t = 0.5 s
    assert "state" in info["privileged"]


def test_default_fault_time_is_drawn_in_10_to_20_s(env):
    onsets = [env.reset(seed=s)[1]["fault"]["faults"][0]["onset"] for s in range(20)]
    assert min(onsets) >= 10 and max(onsets) <= 20 and np.std(onsets) > 1


def test_fault_choices_draw_each_episodes_faults_from_the_seed():
    locked = [{"kind": "locked", "target": "stabilator_left", "onset": 1.0}]
    hard_over = [{"kind": "hard_over", "target": "stabilator_left", "onset": 2.0, "value": 0.05}]
    env = F15FaultEnv(fault_choices=[locked, hard_over])

    def drawn(seed):
        (fault,) = env.reset(seed=seed)[1]["fault"]["faults"]
        return fault["kind"], fault["onset"]

    kinds = [drawn(seed) for seed in range(40)]
    assert set(kinds) == {("locked", 1.0), ("hard_over", 2.0)}  # each choice as given
    assert 10 <= sum(kind == "locked" for kind, _ in kinds) <= 30  # binomial(40, 1/2): p > 0.998
    assert [drawn(seed) for seed in range(40)] == kinds
    # A reset option still names the episode's faults.
    (fault,) = env.reset(seed=0, options={"faults": hard_over})[1]["fault"]["faults"]
    assert fault["kind"] == "hard_over"


def test_fault_choices_are_checked_and_exclusive_with_faults():
    locked = [{"kind": "locked", "target": "stabilator_left", "onset": 1.0}]
    with pytest.raises(ValueError, match="not both"):
        F15FaultEnv(faults=locked, fault_choices=[locked])
    with pytest.raises(ValueError, match="empty"):
        F15FaultEnv(fault_choices=[])
    with pytest.raises(TypeError, match="sequence of fault lists"):
        F15FaultEnv(fault_choices=locked[0])
    with pytest.raises(ValueError, match="unknown actuator 'canard'"):  # every choice checked
        F15FaultEnv(fault_choices=[locked, [{**locked[0], "target": "canard"}]])


def test_sensor_noise_switch_leaves_fault_time_and_other_sensors_unchanged():
    quiet = tuple(
        Sensor(s.name, s.size, 0.0 if s.name == "airspeed" else s.noise_std) for s in FULL_SUITE
    )
    noisy_env, quiet_env = F15FaultEnv(), F15FaultEnv(sensors=quiet)
    noisy_obs, _, noisy_info = _roll_out(noisy_env, 10, seed=11)
    quiet_obs, _, quiet_info = _roll_out(quiet_env, 10, seed=11)
    onset = [i[0]["fault"]["faults"][0]["onset"] for i in (noisy_info, quiet_info)]
    assert onset[0] == onset[1]
    np.testing.assert_array_equal(noisy_obs[:, 1:], quiet_obs[:, 1:])
    assert not np.array_equal(noisy_obs[:, 0], quiet_obs[:, 0])
    truth = [i["state"] for i in quiet_info]
    airspeed = np.linalg.norm(np.array(truth)[:, 3:6], axis=1)
    np.testing.assert_allclose(quiet_obs[:, 0], airspeed, rtol=1e-12)


def test_state_observation_and_degraded_suite():
    env = F15FaultEnv(observation="state")
    obs, info = env.reset(seed=0)
    np.testing.assert_array_equal(obs, info["state"])
    degraded = F15FaultEnv(sensors="degraded")
    obs, _ = degraded.reset(seed=0)
    assert obs.shape == (8,)
    first = obs.copy()
    for k in range(5):
        obs, *_ = degraded.step(degraded.action_trim)
        if k < 4:  # 10 Hz sensors hold their sample for five 50 Hz steps
            np.testing.assert_array_equal(obs, first)
    assert not np.array_equal(obs, first)


def test_loss_of_control_terminates_with_penalty():
    env = F15FaultEnv(crash_penalty=100.0)
    env.reset(seed=0)
    for _ in range(500):
        _, reward, terminated, truncated, info = env.step(np.array([0.0, 1.0, 0.0, 0.0]))
        if terminated:
            break
    assert terminated and not truncated and info["termination_reason"] == "bank beyond 75 deg"
    # The penalty plus the step's cost for each step left: crashing never pays.
    steps_left = round((env.config["episode_time"] - info["time"]) / env.dt)
    assert -reward == pytest.approx(100.0 + (1 + steps_left) * info["step_cost"], rel=1e-12)
    assert steps_left > 0 and info["step_cost"] > (75 / 10) ** 2  # at least the roll error's share


def test_the_episode_terminates_at_its_end_and_never_truncates():
    env = F15FaultEnv(episode_time=0.1)
    env.reset(seed=0)
    steps = [env.step(env.action_trim) for _ in range(5)]
    assert [s[2] for s in steps] == [False, False, False, False, True]
    assert not any(s[3] for s in steps)
    assert [s[4]["termination_reason"] for s in steps] == [None] * 4 + ["episode_end"]
    assert steps[-1][1] == -steps[-1][4]["step_cost"]  # no loss charge at the end


def test_render_rgb_array():
    env = F15FaultEnv(render_mode="rgb_array")
    env.reset(seed=0)
    env.step(env.action_trim)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    env.close()


def test_vector_env_matches_single_envs():
    num_envs, steps = 3, 8
    vec = gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point")
    singles = [F15FaultEnv() for _ in range(num_envs)]
    obs, infos = vec.reset(seed=21)
    single_obs = [e.reset(seed=21 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_array_equal(obs, np.array(single_obs))
    rng = np.random.default_rng(5)
    for _ in range(steps):
        actions = singles[0].action_trim + rng.uniform(-0.1, 0.1, (num_envs, 4))
        obs, rewards, terminated, truncated, infos = vec.step(actions.astype(np.float32))
        for i, env in enumerate(singles):
            o, r, *_, info = env.step(actions[i].astype(np.float32))
            np.testing.assert_array_equal(obs[i], o)
            assert rewards[i] == r
            np.testing.assert_array_equal(infos["state"][i], info["state"])
    assert obs.shape == (num_envs, 13)
    vec.close()


def test_vector_env_autoresets_on_the_next_step():
    vec = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point",
                       episode_time=0.04)  # fmt: skip
    vec.reset(seed=0)
    trim = np.tile(vec.unwrapped.envs[0].action_trim, (2, 1))
    vec.step(trim)
    _, _, terminated, truncated, infos = vec.step(trim)
    assert terminated.all() and not truncated.any()
    assert list(infos["termination_reason"]) == ["episode_end"] * 2
    _, rewards, terminated, truncated, infos = vec.step(trim)
    assert np.all(rewards == 0) and not terminated.any() and not truncated.any()
    np.testing.assert_array_equal(infos["time"], [0.0, 0.0])


def test_sensor_faults_act_on_the_observation():
    faults = [
        {"kind": "sensor_bias", "target": "altitude", "onset": 0.1, "value": 500.0},
        {"kind": "sensor_dropout", "target": "alpha", "onset": 0.1},
    ]
    clean_obs, _, _ = _roll_out(F15FaultEnv(faults=[]), 10, seed=2)
    faulty_obs, _, infos = _roll_out(F15FaultEnv(faults=faults), 10, seed=2)
    onset = 5  # observation index of t = 0.1 s
    np.testing.assert_allclose(faulty_obs[onset:, 9] - clean_obs[onset:, 9], 500.0)
    np.testing.assert_array_equal(faulty_obs[:onset], clean_obs[:onset])
    np.testing.assert_array_equal(faulty_obs[onset:, 1], clean_obs[onset - 1, 1])  # held
    assert not infos[onset]["sensor_valid"][1] and infos[onset - 1]["sensor_valid"][1]


def test_metrics_take_the_crash_cost_out_of_the_last_step():
    from controllers.evaluation import rollout
    from controllers.f15 import episode_metrics

    class FullAileron:
        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return np.array([0.0, 1.0, 0.0, 0.0], np.float32), state

    env = F15FaultEnv(faults=[])
    episode = rollout(env, FullAileron(), seed=0)
    assert episode.terminated and episode.infos[-1]["termination_reason"] == "bank beyond 75 deg"
    metrics = episode_metrics(episode, env, onset=0.0)
    # The roll error grows smoothly: the last step's tracking cost, once the crash cost is
    # taken out, continues the previous steps' (within the growth of one step).
    previous = -np.array(episode.rewards[-3:-1])
    n = len(episode.rewards)
    last = metrics["cost_post_fault"] * n - (-np.sum(episode.rewards[:-1]))
    assert previous[-1] < last < previous[-1] + 2 * (previous[-1] - previous[-2])
    assert metrics["lost"] and metrics["recovery_s"] is None
