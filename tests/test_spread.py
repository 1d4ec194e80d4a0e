"""One-ulp replays (agents.benchmark.spread, scripts/replay_spread.py): the perturbation is
exactly one ulp where it is asked for and nothing anywhere else."""

import math

import gymnasium as gym
import numpy as np
import pytest
from script_loading import load_script

from agents.benchmark import PRETRAINED_DIR, spread, spread_report
from controllers.evaluation import Episode, rollout

RUN = "td3/tether_env_FlexibleTetherRetrieval-v0/seed1"
RIGID = "tether_env/RigidTetherRetrieval-v0"


def _same_episode(a: Episode, b: Episode) -> None:
    np.testing.assert_array_equal(np.array(a.observations), np.array(b.observations))
    np.testing.assert_array_equal(np.array(a.actions), np.array(b.actions))
    np.testing.assert_array_equal(np.array(a.rewards), np.array(b.rewards))
    np.testing.assert_array_equal(a.info_array("state"), b.info_array("state"))


def test_shift_is_one_nextafter_step_and_scales_a_zero_component():
    x = np.array([0.0, -0.3, 1.0, 2.5])
    assert spread.shift_ulps(x, 2, 1)[2] == np.nextafter(1.0, 2.0)
    assert spread.shift_ulps(x, 1, -2)[1] == np.nextafter(np.nextafter(-0.3, -1.0), -1.0)
    assert spread.shift_ulps(x, 0, 1)[0] == np.spacing(2.5)  # an ulp of 0 is a denormal
    np.testing.assert_array_equal(spread.shift_ulps(x, 3, 0), x)
    assert x[2] == 1.0  # a copy


def test_perturbed_start_moves_only_the_asked_component_by_one_ulp():
    kwargs = {"initial_state_std": [0.1, 0.05, 0.05, 0.02]}
    _, plain = gym.make(RIGID, **kwargs).reset(seed=4)
    perturbed = spread.PerturbedStart(gym.make(RIGID, **kwargs), spread.Perturbation("state", 2, 1))
    _, info = perturbed.reset(seed=4)
    expected = plain["state"].copy()
    expected[2] = np.nextafter(expected[2], math.inf)
    np.testing.assert_array_equal(info["state"], expected)
    # The hook is gone after the reset: the unwrapped env resets as before.
    _, again = perturbed.unwrapped.reset(seed=4)
    np.testing.assert_array_equal(again["state"], plain["state"])


def test_perturbed_action_moves_the_first_action_by_one_float32_ulp():
    class Constant:
        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return np.array([0.25], np.float32), state

    policy = spread.PerturbedAction(Constant(), 0, 1)
    first, _ = policy.predict(None, episode_start=True)
    later, _ = policy.predict(None, episode_start=False)
    assert first.dtype == np.float32 and first[0] == np.nextafter(np.float32(0.25), np.inf)
    assert later[0] == np.float32(0.25)


def test_divergence_step_against_hand_built_episodes():
    states = [np.array([1.0, 0.0]), np.array([1.0, 2.0]), np.array([1.0, 3.0])]
    a = Episode(infos=[{"state": s} for s in states])
    b = Episode(infos=[{"state": s + [0.0, 1e-12 * k]} for k, s in enumerate(states)])
    c = Episode(infos=[{"state": s + [0.0, 1e-6 * k]} for k, s in enumerate(states)])
    assert spread.divergence_step(a, a) is None
    assert spread.divergence_step(a, b) is None  # 1e-12 / 3 relative
    assert spread.divergence_step(a, c) == 1
    assert spread.divergence_step(a, Episode(infos=a.infos[:2])) == 2  # ended early


@pytest.fixture(scope="module")
def quick_spread():
    evaluation = spread.agent_evaluation(RUN)
    evaluation.seeds = evaluation.seeds[:1]
    shifts = [spread.Perturbation("state", 2, 0), *spread.perturbations(2, 4)]
    return evaluation, spread.measure_spread(evaluation, shifts, keep_episodes=True)


def test_zero_ulp_replay_is_the_unperturbed_rollout_bit_for_bit(quick_spread):
    evaluation, measured = quick_spread
    env = evaluation.make_env()
    direct = rollout(env, evaluation.make_policy(env), seed=evaluation.seeds[0])
    unperturbed, zero_ulp = measured.episodes[:2]
    _same_episode(unperturbed, direct)
    _same_episode(zero_ulp, direct)
    zero_action = spread.PerturbedAction(evaluation.make_policy(env), 0, 0)
    _same_episode(rollout(env, zero_action, seed=evaluation.seeds[0]), direct)


def test_one_ulp_spread_of_a_shipped_agent_is_finite_and_small_at_first(quick_spread):
    evaluation, measured = quick_spread
    row = measured.row()
    assert row["recorded"] == spread.recorded_cost(PRETRAINED_DIR / RUN)
    assert math.isfinite(row["relative_range"]) and row["relative_range"] >= 0.0
    assert measured.costs.shape == (4, 1)
    # One float32 ulp of the first action parts the trajectories (else it was lost); the
    # float64 ulp of the start may stay below the float32 observation the agent sees.
    assert measured.divergence[3][0] is not None
    assert not np.array_equal(measured.episodes[3].rewards, measured.episodes[0].rewards)
    reference = spread_report.replay_reference(measured)
    assert len(reference["step_costs"]) >= 1
    assert reference["cost_rtol"] >= spread_report.ROUNDING_RTOL


@pytest.mark.slow
def test_script_quick_run_writes_the_report(tmp_path):
    load_script("replay_spread.py").main(
        ["--quick", "--no-benchmark", "--no-progress", "--out", str(tmp_path)]
    )
    text = (tmp_path / "replay_spread.md").read_text()
    assert "- command: `python scripts/replay_spread.py --quick" in text
    assert "- machine: " in text and "torch " in text
    assert RUN in text and "| chaotic |" in text


def test_readme_summary_lists_the_chaotic_figures_by_policy_with_their_largest_spread():
    def row(policy, spread_):
        return {"env_id": "tether_env/X-v0", "scenario": "nominal", "policy": policy,
                "relative_range": spread_}  # fmt: skip

    rows = [row("ppo+filter seed 0", 0.02), row("ppo+filter seed 1", 0.4), row("rhc", 3e-7)]
    text = spread_report.readme_summary(rows)
    assert "X-v0, nominal, `ppo+filter`: up to 40%" in text
    assert "`rhc`" not in text and "at most 3.0e-07" in text
