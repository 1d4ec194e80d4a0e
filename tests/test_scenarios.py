"""Named scenarios: one definition used by the benchmark, the scripts and the RL configs."""

import gymnasium as gym
import numpy as np
import pytest

import agents.benchmark as bench
import tether_env  # noqa: F401
from agents.training import ALGORITHMS, load_config
from tether_env.scenarios import F15_ID, RIGID_ID, TETHER_START_STD, scenario, scenarios


def test_rl_configs_train_on_the_benchmarks_named_scenarios():
    for algo in ALGORITHMS:
        tether = load_config(algo, RIGID_ID).env_kwargs
        assert tether["initial_state_std"] == list(TETHER_START_STD)
        f15 = load_config(algo, F15_ID).env_kwargs
        if "fault_choices" in f15:  # trained on the benchmark's faults, one per episode
            assert f15["fault_choices"] == [
                scenario(F15_ID, name).env_kwargs["faults"] for name in bench.scenarios(F15_ID)
            ]
        else:
            assert f15["faults"] == scenario(F15_ID, "hard_over").env_kwargs["faults"]
        assert f15["observation"] == "state"  # the entry's own keys add to the scenario's
    assert bench.scenarios(RIGID_ID)["perturbed"] == scenario(RIGID_ID, "perturbed")


def test_the_hard_over_is_five_degrees_with_the_onset_in_its_window():
    (fault,) = scenario(F15_ID, "hard_over").env_kwargs["faults"]
    assert fault["value"] == pytest.approx(np.radians(5.0), rel=1e-15)
    env = gym.make(F15_ID, **scenario(F15_ID, "hard_over").env_kwargs)
    onsets = [env.reset(seed=s)[1]["fault"]["faults"][0]["onset"] for s in range(10)]
    assert all(8.0 <= t <= 12.0 for t in onsets) and len(set(onsets)) == 10


def test_any_fault_is_one_of_the_benchmarks_faults_per_episode():
    env = gym.make(F15_ID, **scenario(F15_ID, "any_fault").env_kwargs)
    faults = [env.reset(seed=s)[1]["fault"]["faults"] for s in range(30)]
    assert {f[0]["kind"] for f in faults} == set(bench.scenarios(F15_ID))
    assert all(len(f) == 1 and 8.0 <= f[0]["onset"] <= 12.0 for f in faults)
    episode_time = scenario(F15_ID, "hard_over").env_kwargs["episode_time"]
    assert env.unwrapped.n_steps == round(episode_time / env.unwrapped.dt)


def test_the_nominal_start_is_deterministic_and_the_perturbed_one_is_not():
    starts = {}
    for name in ("nominal", "perturbed"):
        env = gym.make(RIGID_ID, **scenario(RIGID_ID, name).env_kwargs)
        starts[name] = [env.reset(seed=s)[0] for s in range(2)]
    np.testing.assert_array_equal(starts["nominal"][0], starts["nominal"][1])
    assert not np.array_equal(starts["perturbed"][0], starts["perturbed"][1])
    assert scenario(RIGID_ID, "nominal").deterministic


def test_unknown_names_are_rejected_with_the_known_ones():
    with pytest.raises(ValueError, match="known"):
        scenario(RIGID_ID, "hard_over")
    with pytest.raises(ValueError, match="known"):
        scenarios("CartPole-v1")
    scenarios(RIGID_ID)["nominal"].env_kwargs["x"] = 1  # callers get fresh copies
    assert scenario(RIGID_ID, "nominal").env_kwargs == {}
