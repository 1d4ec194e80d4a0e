"""The RL agents shipped in agents/pretrained load and beat a random policy on their task."""

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from agents.benchmark import discover_agents
from agents.training import EVAL_SEEDS, load_agent, load_config
from controllers.evaluation import rollout

RIGID = "tether_env/RigidTetherRetrieval-v0"
SHIPPED = discover_agents(RIGID)


class RandomPolicy:
    def __init__(self, action_space, seed):
        self.space = action_space
        self.space.seed(seed)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return self.space.sample(), state


def test_at_least_three_training_seeds_are_shipped():
    assert len({spec.train_seed for spec in SHIPPED if spec.algo == "ppo"}) >= 3


@pytest.mark.parametrize("spec", SHIPPED, ids=lambda s: f"{s.algo}-seed{s.train_seed}")
def test_shipped_agent_beats_a_random_policy(spec):
    metadata = json.loads((Path(spec.path) / "metadata.json").read_text())
    assert {"command", "seed", "timesteps", "wall_s", "git_revision"} <= set(metadata)
    env_kwargs = load_config(spec.algo, RIGID).env_kwargs
    env = gym.make(RIGID, **env_kwargs)
    agent = load_agent(spec.path)
    seeds = EVAL_SEEDS[:2]
    agent_cost = np.mean([-rollout(env, agent, seed=s).episode_return for s in seeds])
    random_cost = np.mean(
        [-rollout(env, RandomPolicy(env.action_space, s), seed=s).episode_return for s in seeds]
    )
    assert agent_cost < random_cost
