"""The RL agents shipped in agents/pretrained: complete, reproducible, and scored honestly.

Every shipped run must load, act on the environment it was trained on (its configured
environment-side wrappers applied: the F-15's privileged layout, the filter's estimates) and
reproduce the evaluation it recorded at the end of training, as far as another machine reproduces
it (the replay references measured with one-ulp perturbations, see agents.benchmark.spread).
"Beats a random policy" is asserted for the best training seed of each algorithm and
environment, not for every seed: a seed that never learned (reported in the README) is shipped
as the evidence of it.
"""

import json
from collections import defaultdict
from functools import cache
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import agents.benchmark as bench
from agents.benchmark import PRETRAINED_DIR
from agents.policy import action_repeats, recorded_evaluation
from agents.training import ALGORITHMS, make_env
from controllers.evaluation import rollout

RIGID = "tether_env/RigidTetherRetrieval-v0"
FLEXIBLE = "tether_env/FlexibleTetherRetrieval-v0"
F15 = "tether_env/F15Fault-v0"
RUNS = sorted(path.parent for path in PRETRAINED_DIR.glob("**/seed*/model.zip"))
REFERENCES = PRETRAINED_DIR / "replay_references.json"


def _metadata(run: Path) -> dict:
    return json.loads((run / "metadata.json").read_text())


#: Runs shipped outside ``<algo>/``: trained on estimates, and the F-15's first training stage.
VARIANTS = ("filter", "hard_over")


def _variant(run: Path) -> str:
    first = run.relative_to(PRETRAINED_DIR).parts[0]
    return first if first in VARIANTS else "state"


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


def test_five_training_seeds_per_algorithm_and_environment_three_on_estimates():
    seeds = defaultdict(set)
    for run in RUNS:
        metadata = _metadata(run)
        seeds[_variant(run), metadata["algo"], metadata["env_id"]].add(metadata["seed"])
    for env_id in (RIGID, FLEXIBLE, F15):
        for algo in ALGORITHMS:
            assert len(seeds["state", algo, env_id]) >= 5, (algo, env_id)
    for env_id in (RIGID, FLEXIBLE):
        assert len(seeds["filter", "ppo", env_id]) >= 3, env_id


def test_every_shipped_run_decides_at_a_recorded_rate_and_counts_its_samples():
    """The shipped runs come from the current recipe: an action held for several samples
    (agents.wrappers.ActionRepeat), and the samples stepped recorded beside the decisions."""
    for run in RUNS:
        metadata = _metadata(run)
        repeats = action_repeats(metadata)
        assert repeats and repeats[0] > 1, run
        # A run continued from another counts the source's samples and continues from its
        # agent's decisions; the last decision of an episode may hold fewer samples.
        source = metadata.get("init_from", {})
        decisions = metadata["timesteps"] - source.get("agent_timesteps", 0)
        samples = metadata["samples"] - source.get("samples", 0)
        assert decisions < samples <= repeats[0] * decisions, run


def _name(run: Path) -> str:
    return "/".join(run.relative_to(PRETRAINED_DIR).parts)


def _references() -> dict:
    """The replay references of the shipped runs, written by
    ``scripts/replay_spread.py --references agents/pretrained/replay_references.json``."""
    return json.loads(REFERENCES.read_text()) if REFERENCES.exists() else {}


@pytest.mark.slow
@pytest.mark.parametrize("run", RUNS, ids=_name)
def test_shipped_run_is_complete_and_reproduces_its_final_evaluation(run):
    """The recorded evaluation of the shipped checkpoint replayed, as far as another machine
    reproduces it.

    The closed loop is deterministic, but last-bit differences between machines (BLAS and MKL
    kernels, library builds) grow along an episode, so the mean cost recorded in
    evaluations.csv (6 significant digits) is only reproduced to a tolerance, and each step
    only while those differences stay small. Both were measured with
    ``scripts/replay_spread.py --references agents/pretrained/replay_references.json``
    (agents.benchmark.spread): every evaluation seed replayed with the start state moved by one
    float64 ulp (components 0 and 1) and the first action by +-1 float32 ulp (the agents act in
    float32; a different matrix-product kernel changes an action's last bit first). Separately,
    whole evaluations were replayed in subprocesses with OPENBLAS_CORETYPE=Haswell /
    Sandybridge / Prescott (threadpoolctl confirmed the kernel; SkylakeX is an illegal
    instruction on this AMD EPYC), MKL_ENABLE_INSTRUCTIONS=AVX2 / SSE4_2 and
    MKL_CBWR=COMPATIBLE. Observed: the OpenBLAS and MKL instruction switches move episode costs
    by at most 3e-11 relative; MKL_CBWR=COMPATIBLE (another MKL code path, as on another CPU)
    by up to 1.3e-6, as much as one float32 ulp of the first action (1.9e-6): the one-ulp
    perturbations cover what another machine does. (These switches were measured on the runs
    shipped before the current ones, which acted on every sample; the reference file is
    re-measured for every set of shipped runs.)

    So the check is twofold, every figure read from the reference file of that measurement:

    - the first evaluation seed's per-step costs agree with the recorded ones to
      ``prefix_rtol`` = 1e-4 over the recorded prefix: the steps (at most 100) on which every
      perturbed replay stayed within 1e-6, a margin of 100;
    - the mean cost agrees with the recorded one to ``cost_rtol``: 5e-6 (half a unit of the
      sixth digit, relative) plus 10 times the run's measured relative spread of the mean.

    The test passes with MKL_CBWR=COMPATIBLE set (every run), and with
    OPENBLAS_CORETYPE=Sandybridge or ATEN_CPU_CAPABILITY=default (the tether runs).
    """
    from agents.training import load_agent

    metadata = _metadata(run)
    required = {"command", "seed", "timesteps", "wall_s", "git_revision", "environment_wrappers"}
    assert required <= set(metadata)
    assert (run / "vecnormalize.pkl").exists()
    timesteps, recorded = recorded_evaluation(run)
    assert timesteps == metadata.get("selected", {}).get("timesteps", metadata["timesteps"])
    reference = _references()[_name(run)]
    env = _env(metadata)
    agent = load_agent(run)
    episodes = {seed: rollout(env, agent, seed=seed) for seed in metadata["eval_seeds"]}
    prefix = np.asarray(reference["step_costs"])
    assert len(prefix) >= 1
    replayed = -np.asarray(episodes[reference["eval_seed"]].rewards)[: len(prefix)]
    np.testing.assert_allclose(replayed, prefix, rtol=reference["prefix_rtol"], atol=0)
    mean = np.mean([-episode.episode_return for episode in episodes.values()])
    assert mean == pytest.approx(recorded, rel=reference["cost_rtol"])


def _best_runs():
    best = {}
    for run in RUNS:
        metadata = _metadata(run)
        key = (_variant(run), metadata["algo"], metadata["env_id"])
        cost = recorded_evaluation(run)[1]
        if key not in best or cost < best[key][1]:
            best[key] = (run, cost)
    return sorted(run for run, _ in best.values())


#: Algorithms whose best shipped seed does not beat the baseline law yet: TD3's best seed is
#: just behind it (10.35 against 10.30 on the three seeds below; docs/agents.md).
#: Strict: a retraining that beats the law fails here until the mark is removed.
BEHIND_THE_BASELINE_LAW = {"td3"}


def _best_state_runs(env_id: str, short_of_it: set, reason: str):
    """The best state-trained seed of each algorithm on ``env_id``, those of the algorithms in
    ``short_of_it`` marked as strict expected failures."""
    for run in _best_runs():
        metadata = _metadata(run)
        if _variant(run) == "state" and metadata["env_id"] == env_id:
            marks = (
                [pytest.mark.xfail(strict=True, reason=reason)]
                if metadata["algo"] in short_of_it
                else []
            )
            yield pytest.param(run, marks=marks, id=_name(run))


@pytest.mark.parametrize(
    "run",
    list(_best_state_runs(RIGID, BEHIND_THE_BASELINE_LAW, "behind the baseline law at its budget")),
)
def test_best_training_seed_beats_the_baseline_law_on_the_rigid_tether(run):
    """Each algorithm's best seed against the feedback-linearised law on the same perturbed
    starts, both stepped sample by sample (the agent holding its action as it was trained)."""
    from agents.training import load_agent
    from controllers.tether import FeedbackLinearisedRetrieval

    metadata = _metadata(run)
    env = make_env(RIGID, metadata["config"]["env_kwargs"])
    seeds = metadata["eval_seeds"][:3]
    agent = load_agent(run, on_samples=True)
    agent_cost = np.mean([-rollout(env, agent, seed=s).episode_return for s in seeds])
    baseline_cost = np.mean(
        [-rollout(env, FeedbackLinearisedRetrieval(env), seed=s).episode_return for s in seeds]
    )
    assert agent_cost < baseline_cost


@pytest.mark.parametrize("run", _best_runs(), ids=_name)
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


#: Algorithms whose best shipped F-15 seed still loses the aircraft in a fault's episodes (by
#: scenario; TD3's lowest-cost seed leaves the envelope before any fault, the crash cheaper than
#: its flying on), and those whose best seed keeps it but flies the hard-over above the LQR's
#: cost, at their budgets (docs/agents.md). Strict, as above.
LOSES_THE_AIRCRAFT = {"hard_over": {"td3"}, "locked": {"td3"}, "loss_of_effectiveness": {"td3"}}
BEHIND_THE_LQR = {"sac", "td3"}


@cache
def _fault_episodes(run, fault):
    """The run's agent on its first three evaluation seeds after ``fault`` (a benchmark
    scenario); cached, as both tests of a run's hard-over score the same deterministic episodes."""
    from agents.training import load_agent

    return [rollout(_fault_env(run, fault), load_agent(run), seed=s) for s in _eval_seeds(run)]


def _eval_seeds(run):
    return _metadata(run)["eval_seeds"][:3]


def _fault_env(run, fault, wrappers=None):
    """The run's environment (its environment-side wrappers, or ``wrappers``) with the faults of
    the benchmark scenario ``fault`` instead of those it was trained on."""
    metadata = _metadata(run)
    kwargs = {
        key: value
        for key, value in metadata["config"]["env_kwargs"].items()
        if key not in ("faults", "fault_choices")
    }
    kwargs |= bench.scenarios(F15)[fault].env_kwargs
    wrappers = metadata["environment_wrappers"] if wrappers is None else wrappers
    return make_env(F15, kwargs, wrappers)


def _best_f15_runs(short_of_it: dict, reason: str):
    """(run, fault) for the best state-trained F-15 seed of each algorithm and each benchmark
    fault, marked as strict expected failures for the algorithms in ``short_of_it[fault]``."""
    for fault in bench.scenarios(F15):
        for param in _best_state_runs(F15, short_of_it.get(fault, set()), reason):
            (run,) = param.values
            yield pytest.param(run, fault, marks=param.marks, id=f"{param.id}-{fault}")


@pytest.mark.parametrize(
    ("run", "fault"),
    list(_best_f15_runs(LOSES_THE_AIRCRAFT, "loses the aircraft at its budget")),
)
def test_best_training_seed_keeps_control_through_each_fault(run, fault):
    from tether_env.envs.episode_end import ended_in_loss

    assert not any(ended_in_loss(episode.infos[-1]) for episode in _fault_episodes(run, fault))


@pytest.mark.parametrize(
    "run", list(_best_state_runs(F15, BEHIND_THE_LQR, "above the LQR's cost at its budget"))
)
def test_best_training_seed_flies_the_hard_over_below_the_lqr(run):
    """Against the fault-unaware LQR of the nominal model on the same episodes (the LQR deciding
    at every sample, the agent holding its actions)."""
    from controllers.f15 import LinearF15Model, PrivilegedObservation, TrimLQRPolicy

    env = PrivilegedObservation(_fault_env(run, "hard_over", wrappers=[]))
    lqr = TrimLQRPolicy(LinearF15Model(env.unwrapped.plant, env.unwrapped.trim))
    lqr_cost = np.mean([-rollout(env, lqr, seed=s).episode_return for s in _eval_seeds(run)])
    episodes = _fault_episodes(run, "hard_over")
    assert np.mean([-episode.episode_return for episode in episodes]) < lqr_cost
