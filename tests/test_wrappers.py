"""The decision-rate wrappers: ActionRepeat (environment side) and HeldAction (policy side)."""

import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from tiny_agents import train_tiny_ppo

import agents.benchmark as bench
from agents.training import check_wrapper_order, load_agent, make_env
from agents.wrappers import ActionRepeat, HeldAction, TimeFeature, decision_steps
from controllers.evaluation import rollout
from tether_env.scenarios import Scenario

RIGID = "tether_env/RigidTetherRetrieval-v0"
PERTURBED = {"episode_time": 1.0, "initial_state_std": [0.02, 0.02, 0.02, 0.0]}  # 100 samples


def _held_rollout(env, decisions, repeat, seed):
    """Step ``env`` sample by sample holding each of ``decisions`` for ``repeat`` samples;
    per decision: (reward summed in step order, last observation, steps, step_cost summed,
    terminated, truncated)."""
    env.reset(seed=seed)
    results = []
    for action in decisions:
        total, cost, steps = 0.0, 0.0, 0
        for _ in range(repeat):
            obs, reward, terminated, truncated, info = env.step(action)
            total, cost, steps = total + float(reward), cost + info["step_cost"], steps + 1
            if terminated or truncated:
                break
        results.append((total, obs, steps, cost, terminated, truncated))
        if terminated or truncated:
            return results
    raise AssertionError("the episode did not end")


@pytest.mark.parametrize("repeat", [1, 7, 10])
def test_a_decision_sums_the_held_samples_rewards_bit_for_bit(repeat):
    rng = np.random.default_rng(repeat)
    decisions = rng.uniform(-0.5, 0.2, (200, 1)).astype(np.float32)
    expected = _held_rollout(gym.make(RIGID, **PERTURBED), decisions, repeat, seed=4)
    env = ActionRepeat(gym.make(RIGID, **PERTURBED), repeat)
    assert env.observation_space == env.env.observation_space
    assert env.action_space == env.env.action_space
    env.reset(seed=4)
    for k, (total, obs, steps, cost, terminated, truncated) in enumerate(expected):
        got = env.step(decisions[k])
        assert got[1] == total
        np.testing.assert_array_equal(got[0], obs)
        assert got[2:4] == (terminated, truncated)
        assert got[4]["held_steps"] == steps and got[4]["step_cost"] == cost
    assert len(expected) == decision_steps(env, env.unwrapped.n_steps)  # ran to the time limit
    assert sum(r[2] for r in expected) == env.unwrapped.n_steps


def test_the_hold_stops_at_a_termination_inside_it():
    slack = np.array([-1.0], np.float32)  # zero tension over-deploys the tether
    plain = gym.make(RIGID, episode_time=1.0)
    plain.reset(seed=0)
    samples, terminated = 0, False
    while not terminated:
        _, _, terminated, truncated, plain_info = plain.step(slack)
        samples += 1
        assert not truncated
    assert plain_info["termination_reason"] == "overdeployed"
    assert samples % 10 != 0  # the termination falls inside a hold of 10
    env = ActionRepeat(gym.make(RIGID, episode_time=1.0), 10)
    env.reset(seed=0)
    held = []
    while not held or not (terminated or truncated):
        _, _, terminated, truncated, info = env.step(slack)
        held.append(info["held_steps"])
    assert terminated and info["termination_reason"] == plain_info["termination_reason"]
    assert held == [10] * (samples // 10) + [samples % 10]


def test_the_time_feature_counts_decisions_under_a_repeat():
    env = TimeFeature(ActionRepeat(gym.make(RIGID, episode_time=1.0), 7))
    n_steps = env.unwrapped.n_steps
    assert env.max_steps == math.ceil(n_steps / 7)
    assert TimeFeature(ActionRepeat(ActionRepeat(gym.make(RIGID), 3), 2)).max_steps == (
        math.ceil(math.ceil(gym.make(RIGID).unwrapped.n_steps / 3) / 2)
    )
    obs, _ = env.reset(seed=0)
    features = [obs[-1]]
    done = False
    while not done:
        obs, _, terminated, truncated, _ = env.step(np.array([-0.25], np.float32))
        features.append(obs[-1])
        done = terminated or truncated
    assert terminated and not truncated
    np.testing.assert_allclose(features, np.linspace(1.0, 0.0, env.max_steps + 1), atol=1e-6)


def test_bad_repeats_and_wrapper_orders_raise():
    for bad in (0, -1, 2.0, True):
        with pytest.raises(ValueError, match="positive integer"):
            ActionRepeat(gym.make(RIGID), bad)
        with pytest.raises(ValueError, match="positive integer"):
            HeldAction(None, bad)
    with pytest.raises(ValueError, match="before ActionRepeat"):
        make_env(RIGID, {"observation": "measurement"},
                 [{"agents.wrappers.ActionRepeat": {"repeat": 2}},
                  "agents.wrappers.FilteredObservation"])  # fmt: skip
    with pytest.raises(ValueError, match="must come before"):
        check_wrapper_order(["agents.wrappers.TimeFeature",
                             {"agents.wrappers.ActionRepeat": {"repeat": 2}}])  # fmt: skip
    check_wrapper_order([{"agents.wrappers.ActionRepeat": {"repeat": 2}},
                         "agents.wrappers.TimeFeature"])  # fmt: skip


class _Counter:
    """A policy whose action is the number of times it was called."""

    def __init__(self):
        self.calls = 0

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        self.calls += 1
        return np.array([float(self.calls)]), state


def test_held_action_decides_every_repeat_calls_and_at_every_episode_start():
    held = HeldAction(_Counter(), 3)
    actions = [held.predict(None, episode_start=i in (0, 4))[0][0] for i in range(9)]
    assert actions == [1, 1, 1, 2, 3, 3, 3, 4, 4]
    assert held.decided == [True, False, False, True, True, False, False, True, False]


@pytest.fixture(scope="module")
def repeat_agent(tmp_path_factory):
    """A tiny PPO agent trained behind ActionRepeat(4), in the pretrained layout."""
    env_kwargs = {"episode_time": 0.3, "initial_state_std": [0.02, 0.02, 0.02, 0.0]}
    return train_tiny_ppo(
        tmp_path_factory.mktemp("repeat"),
        RIGID,
        "  n_envs: 1\n  n_steps: 64\n  batch_size: 32\n  n_epochs: 1\n"
        f"  env_kwargs: {json.dumps(env_kwargs)}\n"
        "  wrappers:\n    - agents.wrappers.ActionRepeat: {repeat: 4}\n"
        "    - agents.wrappers.TimeFeature\n    - agents.wrappers.CenteredAction: {center: -0.25}\n"
        "  normalize: {norm_obs: true}\n",
        timesteps=128,
    ), env_kwargs


def test_a_run_records_its_hold_and_the_benchmark_replays_it_on_every_sample(repeat_agent):
    root, env_kwargs = repeat_agent
    (spec,) = bench.discover_agents(RIGID, root)
    metadata = json.loads((Path(spec.path) / "metadata.json").read_text())
    assert metadata["environment_wrappers"] == [{"agents.wrappers.ActionRepeat": {"repeat": 4}}]
    n_steps = gym.make(RIGID, **env_kwargs).unwrapped.n_steps
    assert metadata["time_feature_steps"] == math.ceil(n_steps / 4)
    scenario = Scenario("test", env_kwargs)
    seed = 10_000
    result = bench.run_episode(bench.EpisodeTask(RIGID, scenario, spec, seed, keep_trajectory=True))
    record = result["record"]
    trained_on = make_env(RIGID, env_kwargs, metadata["environment_wrappers"])
    direct = rollout(trained_on, load_agent(spec.path), seed=seed)
    assert record["steps"] == n_steps and len(direct.rewards) == math.ceil(n_steps / 4)
    assert len(result["latency_ms"]) == len(direct.rewards)  # the decisions' latencies
    assert record["cost"] == pytest.approx(-direct.episode_return, rel=1e-13)
    samples = [
        sum(i["held_steps"] for i in direct.infos[1 : k + 1]) for k in range(len(direct.infos))
    ]
    np.testing.assert_array_equal(
        result["trajectory"]["state"][samples], direct.info_array("state")
    )
    # load_agent(on_samples=True) holds the action itself: the same trajectory on the raw env.
    on_samples = rollout(
        gym.make(RIGID, **env_kwargs), load_agent(spec.path, on_samples=True), seed=seed
    )
    assert -on_samples.episode_return == pytest.approx(record["cost"], rel=1e-13)
    # Without the hold, the same agent flies another trajectory.
    free = rollout(gym.make(RIGID, **env_kwargs), load_agent(spec.path), seed=seed)
    assert -free.episode_return != pytest.approx(record["cost"], rel=1e-9)


def test_the_benchmark_refuses_a_recorded_wrapper_it_cannot_reproduce(repeat_agent, tmp_path):
    import shutil

    root, _ = repeat_agent
    (spec,) = bench.discover_agents(RIGID, root)
    copy = tmp_path / "run"
    shutil.copytree(spec.path, copy)
    metadata = json.loads((copy / "metadata.json").read_text())
    metadata["environment_wrappers"] = ["gymnasium.wrappers.ClipReward"]
    (copy / "metadata.json").write_text(json.dumps(metadata))
    with pytest.raises(ValueError, match="does not reproduce"):
        bench.build_policy(bench.PolicySpec("x", "rl", "ppo", str(copy)), gym.make(RIGID))
