"""The RL agents shipped in agents/pretrained: complete, reproducible, and scored honestly.

Every shipped run must load, act on the environment it was trained on (its configured
environment-side wrappers applied: the F-15's privileged layout, the filter's estimates) and
reproduce the evaluation it recorded at the end of training. "Beats a random policy" is asserted
for the best training seed of each algorithm and environment, not for every seed: a seed that
never learned (reported in the README) is shipped as the evidence of it.
"""

import csv
import json
from collections import defaultdict
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from agents.benchmark import PRETRAINED_DIR
from agents.training import ALGORITHMS, make_env
from controllers.evaluation import rollout

RIGID = "tether_env/RigidTetherRetrieval-v0"
FLEXIBLE = "tether_env/FlexibleTetherRetrieval-v0"
F15 = "tether_env/F15Fault-v0"
RUNS = sorted(path.parent for path in PRETRAINED_DIR.glob("**/seed*/model.zip"))


def _metadata(run: Path) -> dict:
    return json.loads((run / "metadata.json").read_text())


def _variant(run: Path) -> str:
    return "filter" if run.relative_to(PRETRAINED_DIR).parts[0] == "filter" else "state"


def _last_evaluation(run: Path) -> tuple[int, float]:
    with open(run / "evaluations.csv") as handle:
        last = list(csv.DictReader(handle))[-1]
    return int(last["timesteps"]), float(last["mean_cost"])


class RandomPolicy:
    def __init__(self, action_space, seed):
        self.space = action_space
        self.space.seed(seed)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return self.space.sample(), state


def _env(metadata: dict) -> gym.Env:
    """The environment the agent was trained and evaluated on, without the agent-side wrappers
    (the agent applies those itself)."""
    config = metadata["config"]
    return make_env(metadata["env_id"], config["env_kwargs"], metadata["environment_wrappers"])


def test_three_training_seeds_per_algorithm_and_environment():
    seeds = defaultdict(set)
    for run in RUNS:
        metadata = _metadata(run)
        seeds[_variant(run), metadata["algo"], metadata["env_id"]].add(metadata["seed"])
    for env_id in (RIGID, FLEXIBLE, F15):
        for algo in ALGORITHMS:
            assert len(seeds["state", algo, env_id]) >= 3, (algo, env_id)
    for env_id in (RIGID, FLEXIBLE):
        assert len(seeds["filter", "ppo", env_id]) >= 3, env_id


@pytest.mark.slow
@pytest.mark.parametrize("run", RUNS, ids=lambda r: "/".join(r.relative_to(PRETRAINED_DIR).parts))
def test_shipped_run_is_complete_and_reproduces_its_final_evaluation(run):
    from agents.training import load_agent

    metadata = _metadata(run)
    required = {"command", "seed", "timesteps", "wall_s", "git_revision", "environment_wrappers"}
    assert required <= set(metadata)
    assert (run / "vecnormalize.pkl").exists()
    timesteps, recorded = _last_evaluation(run)
    assert timesteps == metadata["timesteps"]
    # The final evaluation replayed: the agent, its frozen normalisation and the env are
    # deterministic, so its mean cost (written with 6 significant digits) is reproduced.
    env = _env(metadata)
    agent = load_agent(run)
    costs = [-rollout(env, agent, seed=seed).episode_return for seed in metadata["eval_seeds"]]
    assert float(f"{np.mean(costs):.6g}") == pytest.approx(recorded, rel=1e-9)


def _best_runs():
    best = {}
    for run in RUNS:
        metadata = _metadata(run)
        key = (_variant(run), metadata["algo"], metadata["env_id"])
        cost = _last_evaluation(run)[1]
        if key not in best or cost < best[key][1]:
            best[key] = (run, cost)
    return sorted(run for run, _ in best.values())


@pytest.mark.parametrize(
    "run", _best_runs(), ids=lambda r: "/".join(r.relative_to(PRETRAINED_DIR).parts)
)
def test_best_training_seed_beats_a_random_policy(run):
    from agents.training import load_agent

    metadata = _metadata(run)
    env = _env(metadata)
    seeds = metadata["eval_seeds"][:2]
    agent = load_agent(run)
    agent_cost = np.mean([-rollout(env, agent, seed=s).episode_return for s in seeds])
    random_cost = np.mean(
        [-rollout(env, RandomPolicy(env.action_space, s), seed=s).episode_return for s in seeds]
    )
    assert agent_cost < random_cost
