"""The SB3 VecEnv adapter over Gymnasium vector envs, against SB3's DummyVecEnv."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from stable_baselines3.common.vec_env import DummyVecEnv

import tether_env  # noqa: F401  (registers the environments)
from agents.vec_env import GymnasiumVecEnv, unbatch_infos

RIGID = "tether_env/RigidTetherRetrieval-v0"
F15 = "tether_env/F15Fault-v0"
# One second of nondimensional time (100 samples). From the rest state, full tension tumbles the
# subsatellite and zero tension over-deploys the tether before the end; the middle one runs to
# the time limit: episodes of three sub-environments end on different steps.
SHORT = {"episode_time": 1.0}
LEVELS = np.array([1.0, -1.0, 0.0])
PERTURBED = {**SHORT, "initial_state_std": [0.01, 0.01, 0.01, 0.0]}


def _rigid(**kwargs):
    return lambda: gym.make(RIGID, **kwargs)


def _actions(rng, steps):
    """Per-step actions of the three sub-environments: their levels with a little noise."""
    return [
        (LEVELS + rng.uniform(-0.05, 0.05, 3))[:, None].astype(np.float32) for _ in range(steps)
    ]


def _compare(ours, dummy, actions, *, exact: bool):
    """Step both VecEnvs with ``actions`` and compare everything SB3 reads; returns the number
    of steps on which some but not all, and all sub-environments ended."""
    close = (
        np.testing.assert_array_equal
        if exact
        else lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)
    )
    close(ours.reset(), dummy.reset())
    partial = every = 0
    for action in actions:
        obs, rewards, dones, infos = ours.step(action)
        d_obs, d_rewards, d_dones, d_infos = dummy.step(action)
        close(obs, d_obs)
        assert rewards.dtype == d_rewards.dtype
        if exact:
            np.testing.assert_array_equal(rewards, d_rewards)
        else:
            np.testing.assert_allclose(rewards, d_rewards, rtol=1e-6)
        np.testing.assert_array_equal(dones, d_dones)
        for info, d_info in zip(infos, d_infos, strict=True):
            # The batched rigid tether reports all but the single env's commanded_tension.
            assert set(info) == set(d_info) if exact else set(info) <= set(d_info), (info, d_info)
            assert info["TimeLimit.truncated"] == d_info["TimeLimit.truncated"]
            assert info["termination_reason"] == d_info["termination_reason"]
            if "terminal_observation" in d_info:
                close(info["terminal_observation"], d_info["terminal_observation"])
        for info, d_info in zip(ours.reset_infos, dummy.reset_infos, strict=True):
            # After an autoreset step, the batched env's reset info is that step's info.
            assert set(info) == set(d_info) if exact else {"state", "time"} <= set(info)
            close(info["state"], d_info["state"])
            assert info["time"] == d_info["time"]
        partial += 0 < dones.sum() < len(dones)
        every += dones.all()
    return partial, every


@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_the_adapter_of_gymnasiums_sync_vector_env_is_dummy_vec_env_bit_for_bit(mode):
    """Every autoreset mode, perturbed starts (sub-env i seeded seed + i), over episodes
    ending on different steps."""
    ours = GymnasiumVecEnv(SyncVectorEnv([_rigid(**PERTURBED)] * 3, autoreset_mode=mode))
    dummy = DummyVecEnv([_rigid(**PERTURBED)] * 3)
    ours.seed(7)
    dummy.seed(7)
    partial, _ = _compare(ours, dummy, _actions(np.random.default_rng(0), 350), exact=True)
    assert partial >= 6  # two early ends in each of three rounds at least


def test_the_adapter_of_the_batched_rigid_tether_matches_dummy_vec_env():
    """NEXT_STEP: all ending together (the time limit of the same start) and some ending before
    others (the partial reset). The batched plant agrees with the single one to round-off."""
    vec = gym.make_vec(RIGID, num_envs=3, vectorization_mode="vector_entry_point", **SHORT)
    ours = GymnasiumVecEnv(vec)
    assert ours.autoreset_mode == AutoresetMode.NEXT_STEP
    dummy = DummyVecEnv([_rigid(**SHORT)] * 3)
    partial, every = _compare(ours, dummy, _actions(np.random.default_rng(1), 350), exact=False)
    assert partial >= 6
    hold = [np.zeros((3, 1), np.float32)] * 250  # every episode to its time limit, together
    partial, every = _compare(ours, dummy, hold, exact=False)
    assert (partial, every) == (0, 2)


def test_the_adapter_of_the_batched_f15_is_dummy_vec_env_bit_for_bit():
    kwargs = {"episode_time": 0.2}
    vec = gym.make_vec(F15, num_envs=3, vectorization_mode="vector_entry_point", **kwargs)
    ours = GymnasiumVecEnv(vec)
    dummy = DummyVecEnv([lambda: gym.make(F15, **kwargs)] * 3)
    ours.seed(21)
    dummy.seed(21)
    trim = dummy.get_attr("action_trim")[0]
    rng = np.random.default_rng(5)
    steps = 3 * gym.make(F15, **kwargs).unwrapped.n_steps + 2
    actions = [(trim + rng.uniform(-0.05, 0.05, (3, 4))).astype(np.float32) for _ in range(steps)]
    partial, every = _compare(ours, dummy, actions, exact=True)
    assert (partial, every) == (0, 3)
    assert ours.get_attr("n_steps") == dummy.get_attr("n_steps")


class _NoPartialReset(gym.vector.VectorWrapper):
    """A NEXT_STEP vector env that cannot reset a subset of its sub-environments."""

    def reset(self, *, seed=None, options=None):
        if options and "reset_mask" in options:
            raise ValueError("unknown reset option 'reset_mask'")
        return self.env.reset(seed=seed, options=options)


def test_a_next_step_env_without_partial_reset_says_so_when_some_episodes_end_early():
    vec = gym.make_vec(RIGID, num_envs=3, vectorization_mode="vector_entry_point", **SHORT)
    ours = GymnasiumVecEnv(_NoPartialReset(vec))
    ours.reset()
    with pytest.raises(NotImplementedError, match="reset_mask"):
        for action in _actions(np.random.default_rng(0), 100):
            ours.step(action)


def test_seed_and_options_reach_the_vector_env():
    vec = gym.make_vec(RIGID, num_envs=2, vectorization_mode="vector_entry_point", **PERTURBED)
    ours = GymnasiumVecEnv(vec)
    ours.seed(3)
    first = ours.reset()
    second = ours.reset()  # a seed is used once
    ours.seed(3)
    np.testing.assert_array_equal(ours.reset(), first)
    assert not np.array_equal(first, second)
    start = [0.1, 0.0, 0.8, 0.0]
    vec_same = gym.make_vec(RIGID, num_envs=2, vectorization_mode="vector_entry_point", **SHORT)
    ours = GymnasiumVecEnv(vec_same)
    ours.set_options({"initial_state": start})
    np.testing.assert_array_equal(ours.reset(), [start, start])
    ours.set_options([{"initial_state": start}, {}])
    with pytest.raises(ValueError, match="one options dict"):
        ours.reset()


def test_attributes_and_methods_of_batched_and_listed_sub_environments():
    vec = gym.make_vec(RIGID, num_envs=3, vectorization_mode="vector_entry_point", **SHORT)
    batched = GymnasiumVecEnv(vec)
    assert batched.get_attr("n_steps") == [vec.unwrapped.n_steps] * 3
    assert batched.get_attr("n_steps", indices=[1]) == [vec.unwrapped.n_steps]
    assert batched.env_is_wrapped(gym.Wrapper) == [False] * 3
    with pytest.raises(NotImplementedError, match="one batch"):
        batched.env_method("reset")
    with pytest.raises(NotImplementedError, match="all 3"):
        batched.set_attr("flag", 1, indices=[0])
    batched.set_attr("flag", 1)
    assert batched.get_attr("flag") == [1, 1, 1]
    listed = GymnasiumVecEnv(SyncVectorEnv([_rigid(**SHORT)] * 2))
    listed.set_attr("flag", 2, indices=[1])
    assert [getattr(e, "flag", None) for e in listed.vector_env.envs] == [None, 2]
    listed.reset()
    times = listed.env_method("get_wrapper_attr", "n_steps")
    assert times == [vec.unwrapped.n_steps] * 2


def test_unbatched_infos_honour_gymnasium_masks():
    infos = {"a": np.array([1, 2]), "_a": np.array([True, False]), "b": 5, "c": {"d": [7, 8]}}
    assert unbatch_infos(infos, 2) == [{"a": 1, "b": 5, "c": {"d": 7}}, {"b": 5, "c": {"d": 8}}]


def test_a_partial_reset_of_the_batched_rigid_tether_restarts_only_the_masked_rows():
    vec = gym.make_vec(RIGID, num_envs=3, vectorization_mode="vector_entry_point", **SHORT)
    single = gym.make(RIGID, **SHORT)
    start = np.array([0.0, 0.0, 1.0, 0.0])
    vec.reset(options={"initial_state": start})
    single.reset(options={"initial_state": start})
    action = np.full((3, 1), -0.25, np.float32)
    for _ in range(10):
        obs, *_ = vec.step(action)
        single_obs, *_, single_info = single.step(action[0])
    other = [0.1, 0.0, 0.9, 0.0]
    obs, info = vec.reset(options={"reset_mask": np.array([False, True, False]),
                                   "initial_state": other})  # fmt: skip
    np.testing.assert_array_equal(obs[1], other)
    assert info["time"][1] == 0.0 and info["time"][0] == info["time"][2] == single_info["time"]
    for _ in range(5):
        obs, *_ = vec.step(action)
        single_obs, *_ = single.step(action[0])
    np.testing.assert_allclose(obs[[0, 2]], [single_obs, single_obs], rtol=1e-13, atol=1e-14)
    with pytest.raises(TypeError, match="bool"):
        vec.reset(options={"reset_mask": [True, False, False]})
    with pytest.raises(ValueError, match="True entry"):
        vec.reset(options={"reset_mask": np.zeros(3, bool)})


def test_ppo_learns_on_the_adapter():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    vec = gym.make_vec(RIGID, num_envs=8, vectorization_mode="vector_entry_point", episode_time=0.5)
    model = PPO("MlpPolicy", VecMonitor(GymnasiumVecEnv(vec)), n_steps=256, batch_size=256,
                n_epochs=1, seed=0, device="cpu")  # fmt: skip
    model.learn(2048)
    assert model.num_timesteps == 2048
    lengths = [episode["l"] for episode in model.ep_info_buffer]
    assert len(lengths) >= 2048 // 50 - 8 and max(lengths) <= 50


def test_the_reward_floor_raises_only_the_rewards_below_it():
    from agents.vec_env import RewardFloor

    class Lumps(gym.Env):
        observation_space = gym.spaces.Box(-1.0, 1.0, (1,))
        action_space = gym.spaces.Box(-1.0, 1.0, (1,))

        def reset(self, *, seed=None, options=None):
            self.t = 0
            return np.zeros(1, np.float32), {}

        def step(self, action):
            self.t += 1
            reward = [-0.5, -250.0, -99.0][self.t % 3]
            return np.zeros(1, np.float32), reward, self.t == 6, False, {}

    floored = RewardFloor(DummyVecEnv([Lumps]), -100.0)
    floored.reset()
    seen = [floored.step(np.zeros((1, 1)))[1][0] for _ in range(6)]
    assert seen == [-100.0, -99.0, -0.5, -100.0, -99.0, -0.5]
    for bad in (0.0, 5.0, float("nan"), float("-inf")):
        with pytest.raises(ValueError, match="reward_floor"):
            RewardFloor(DummyVecEnv([Lumps]), bad)
