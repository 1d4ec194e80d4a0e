"""The head-to-head benchmark runner: every policy kind, reproducibility, agreement with SB3."""

import json
import math
import runpy
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from scipy import stats
from tiny_agents import train_tiny_ppo

import agents.benchmark as bench
from agents.benchmark.families.tether import SUCCESS_TOLERANCE
from agents.training import EVAL_SEEDS
from controllers.tether import FeedbackLinearisedRetrieval

RIGID = "tether_env/RigidTetherRetrieval-v0"
FLEXIBLE = "tether_env/FlexibleTetherRetrieval-v0"
SHORT = {"episode_time": 0.2}  # 20 samples
SEEDS = EVAL_SEEDS[:2]
SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "benchmark.py"


@pytest.fixture(scope="module")
def agents_root(tmp_path_factory):
    """A tiny PPO agent in the pretrained layout <root>/ppo/<env>/seed0 (a 2048-step agent)."""
    return train_tiny_ppo(
        tmp_path_factory.mktemp("pretrained"),
        RIGID,
        "  n_envs: 1\n  n_steps: 512\n  batch_size: 128\n  n_epochs: 2\n"
        "  env_kwargs: {episode_time: 0.2}\n  wrappers: [agents.wrappers.TimeFeature]\n"
        "  normalize: {norm_obs: true, norm_reward: true}\n",
        timesteps=2048,
    )


def _specs(agents_root):
    rhc = bench.PolicySpec("rhc", "rhc", options={"degree": 16})
    (agent,) = bench.discover_agents(RIGID, agents_root)
    return [
        rhc,
        bench.with_filter(rhc),
        bench.PolicySpec("baseline", "baseline"),
        agent,
        bench.with_filter(agent),
    ]


@pytest.fixture(scope="module")
def every_kind(agents_root):
    """Every policy kind on the rigid env, perturbed starts, 2 seeds, 20-sample episodes."""
    tasks = bench.episode_tasks(
        [RIGID], ["perturbed"], {RIGID: _specs(agents_root)}, SEEDS, env_kwargs=SHORT
    )
    return tasks, bench.run_tasks(tasks, workers=1, progress=False)


def test_every_kind_runs_with_well_formed_records(every_kind):
    tasks, results = every_kind
    assert {t.policy.kind for t in tasks} == set(bench.KINDS)
    assert len(results) == len(bench.KINDS) * len(SEEDS)
    for result in results:
        record = result["record"]
        assert record["steps"] == 20 and len(result["latency_ms"]) == 20
        assert math.isfinite(record["cost"]) and record["cost"] > 0
        assert not record["lost"] and not record["success"]  # 20 samples: far from 0.05
        assert record["latency_ms_median"] <= record["latency_ms_p95"] <= record["latency_ms_max"]
        assert record["deadline_misses"] == 0  # the deadline is 8.84 s
        if "trajectory" in result:
            final = result["trajectory"]["state"][-1]
            assert record["final_length_error"] == pytest.approx(abs(final[2] - 0.05))
    agent = [r["record"] for r in results if r["record"]["kind"] == "rl"]
    assert all(r["algo"] == "ppo" and r["train_seed"] == 0 for r in agent)


def test_common_random_numbers_and_the_oracle_bounds_every_policy(every_kind):
    _, results = every_kind
    starts = {}
    for result in results:
        if "trajectory" in result:  # the first seed of every policy
            starts.setdefault(result["record"]["seed"], []).append(result["trajectory"]["state"][0])
    (first_seed_starts,) = starts.values()
    np.testing.assert_array_equal(first_seed_starts, [first_seed_starts[0]] * len(bench.KINDS))
    oracle = {
        r["record"]["seed"]: r["record"]["oracle_cost"]
        for r in results
        if r["record"]["kind"] == "rhc"
    }
    assert all(math.isfinite(v) for v in oracle.values()) and len(set(oracle.values())) == 2
    assert not any(r["record"]["oracle_failed"] for r in results)
    for result in results:  # the open-loop optimum is a lower bound of every closed loop
        record = result["record"]
        assert record["cost"] >= oracle[record["seed"]] - 1e-6


def test_summary_has_the_issue_json_layout(every_kind):
    _, results = every_kind
    summary = json.loads(bench.to_json(bench.summarise(results)))
    policies = summary["envs"][RIGID]["policies"]
    assert set(policies) == {"rhc", "rhc+filter", "baseline", "ppo", "ppo+filter"}
    for name, entry in policies.items():
        assert entry["kind"] in bench.KINDS
        assert set(entry["cost"]) == {"mean", "ci95"}
        lo, hi = entry["cost"]["ci95"]
        assert lo <= entry["cost"]["mean"] <= hi
        assert set(entry["latency_ms"]) == {"median", "p95", "max"}
        assert {"success_rate", "violations", "deadline_misses", "fallbacks"} <= set(entry)
        assert entry["episodes"] == 2
        assert entry["train_seeds"] == ([0] if name.startswith("ppo") else [])
        assert entry["oracle_gap"]["mean"] >= -1e-6
        if entry["kind"] == "rl":
            (steps,) = entry["training"]["timesteps"]
            assert steps >= 2048 and entry["training"]["wall_s"][0] > 0
    cost = {(r["record"]["policy"], r["record"]["seed"]): r["record"]["cost"] for r in results}
    baseline = np.array([cost["baseline", seed] for seed in SEEDS])
    rhc = np.array([cost["rhc", seed] for seed in SEEDS])
    assert policies["baseline"]["cost"]["mean"] == pytest.approx(baseline.mean())
    assert policies["baseline"]["cost_minus_rhc"]["mean"] == pytest.approx((baseline - rhc).mean())
    assert policies["baseline"]["beats_rhc_rate"] == np.mean(baseline < rhc)
    assert "cost_minus_rhc" not in policies["rhc"]
    assert "| perturbed | baseline | 2 |" in bench.markdown_table(bench.summarise(results))


def _deterministic_json(results):
    """The records without their timing fields, as JSON text (NaN compares equal as null)."""
    return bench.to_json([bench.deterministic_part(r["record"]) for r in results])


@pytest.mark.slow  # ~11 s idle, ~22 s on a loaded machine: two spawned workers import torch
def test_same_seeds_give_identical_results_serial_and_in_the_process_pool(agents_root):
    specs = [s for s in _specs(agents_root) if s.kind in ("rhc", "rl+filter", "baseline")]
    tasks = bench.episode_tasks(
        [RIGID, FLEXIBLE],
        ["nominal", "perturbed"],
        {RIGID: specs, FLEXIBLE: specs[::2]},
        SEEDS,
        env_kwargs={"episode_time": 0.05},
        oracle=False,
    )
    serial = bench.run_tasks(tasks, workers=1, progress=False)
    pooled = bench.run_tasks(tasks, workers=2, progress=False)
    assert _deterministic_json(serial) == _deterministic_json(pooled)
    perturbed = [r["record"]["cost"] for r in serial if r["record"]["scenario"] == "perturbed"]
    assert len(set(perturbed)) == len(perturbed)  # different seeds, different episodes


def test_ray_backend_gives_the_local_results():
    pytest.importorskip("ray")
    specs = [bench.PolicySpec("baseline", "baseline"), bench.PolicySpec("rhc", "rhc")]
    tasks = bench.episode_tasks([RIGID], ["perturbed"], {RIGID: specs}, SEEDS, env_kwargs=SHORT)
    local = bench.run_tasks(tasks, workers=1, progress=False)
    ray_results = bench.run_tasks(tasks, backend="ray", workers=2, progress=False)
    assert _deterministic_json(local) == _deterministic_json(ray_results)


@pytest.mark.slow  # ~11 s idle, ~22 s loaded: two spawned workers each train a tiny PPO
def test_training_seeds_run_as_parallel_tasks(agents_root, tmp_path):
    jobs = [
        bench.TrainingJob(
            "ppo",
            RIGID,
            seed,
            str(tmp_path / f"seed{seed}"),
            timesteps=512,
            config_path=str(agents_root / "ppo.yml"),
            eval_freq=512,
            eval_seeds=EVAL_SEEDS[:1],
        )
        for seed in (3, 4)
    ]
    runs = bench.train_runs(jobs, workers=2, progress=False)
    assert runs == [job.out_dir for job in jobs]
    for job in jobs:
        metadata = json.loads((Path(job.out_dir) / "metadata.json").read_text())
        assert metadata["seed"] == job.seed and metadata["timesteps"] == 512


def test_sb3_evaluate_policy_agrees_with_the_runner(agents_root):
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import DummyVecEnv

    scenario = bench.scenarios(RIGID)["perturbed"]
    kwargs = {**scenario.env_kwargs, **SHORT}
    specs = [bench.PolicySpec("baseline", "baseline"), bench.discover_agents(RIGID, agents_root)[0]]
    tasks = bench.episode_tasks([RIGID], ["perturbed"], {RIGID: specs}, SEEDS, env_kwargs=SHORT)
    ours = {
        (r["record"]["policy"], r["record"]["seed"]): r["record"]["cost"]
        for r in bench.run_tasks(tasks, workers=1, progress=False)
    }
    for spec in specs:
        for seed in SEEDS:
            venv = DummyVecEnv([lambda: gym.make(RIGID, **kwargs)])
            venv.seed(seed)
            policy = bench.build_policy(spec, venv.envs[0])
            rewards, lengths = evaluate_policy(
                policy, venv, n_eval_episodes=1, return_episode_rewards=True, warn=False
            )
            assert lengths == [20]
            np.testing.assert_allclose(-rewards[0], ours[spec.name, seed], rtol=1e-6)


def test_an_agent_trained_on_estimates_is_scored_behind_the_filter_it_was_trained_with(tmp_path):
    from agents.training import load_agent, make_env
    from controllers.evaluation import rollout

    scenario = bench.scenarios(RIGID)["perturbed"]
    env_kwargs = {**scenario.env_kwargs, **SHORT, "observation": "measurement"}
    root = train_tiny_ppo(
        tmp_path,
        RIGID,
        "  n_envs: 1\n  n_steps: 128\n  batch_size: 64\n  n_epochs: 1\n"
        f"  env_kwargs: {json.dumps(env_kwargs)}\n"
        "  wrappers: [agents.wrappers.FilteredObservation, agents.wrappers.TimeFeature]\n"
        "  normalize: {norm_obs: true}\n",
        timesteps=128,
        variant="filter",
    )
    (spec,) = bench.discover_agents(RIGID, root)
    assert (spec.kind, spec.name) == ("rl+filter", "ppo on estimates")
    record = bench.run_episode(bench.EpisodeTask(RIGID, scenario, spec, SEEDS[0], SHORT))["record"]
    trained_on = make_env(RIGID, env_kwargs, ["agents.wrappers.FilteredObservation"])
    direct = rollout(trained_on, load_agent(spec.path), seed=SEEDS[0])
    assert record["cost"] == -direct.episode_return and record["fallbacks"] == 0


def test_baseline_retrieves_the_paper_task_with_the_law_it_states():
    env = gym.make(RIGID)
    policy = FeedbackLinearisedRetrieval(env)
    obs = np.array([0.2, -0.1, 0.7, -0.05])
    theta, rate, lam, lam_rate = obs
    w, k = 1.0, 2.0
    u = lam * ((rate + 1) ** 2 + 3 * np.cos(theta) ** 2 - 1) + w**2 * (lam - 0.05)
    u += 2 * w * lam_rate - k * lam * rate
    action, _ = policy.predict(obs)
    assert action.shape == (1,)
    assert action[0] == pytest.approx(env.unwrapped.tension_to_action(u), rel=1e-6)
    batch, _ = policy.predict(np.stack([obs, obs]))
    assert batch.shape == (2, 1)
    from controllers.evaluation import rollout

    episode = rollout(env, policy, seed=0)
    states = episode.info_array("state")
    assert episode.terminated and episode.infos[-1]["termination_reason"] == "episode_end"
    assert abs(states[-1, 2] - 0.05) < SUCCESS_TOLERANCE
    assert np.degrees(np.abs(states[:, 0]).max()) < 45.0


def test_interquartile_mean_across_training_seeds_and_a_reproducible_bootstrap():
    per_seed = {0: [1.0, 1.2], 1: [2.0, 2.2], 2: [3.0, 3.2], 3: [100.0, 100.2]}
    results = [
        {
            "record": {
                "env_id": RIGID,
                "scenario": "perturbed",
                "policy": "ppo",
                "kind": "rl",
                "algo": "ppo",
                "train_seed": seed,
                "seed": i,
                "cost": cost,
                "success": False,
                "slack_steps": 0,
                "negative_tension_requests": 0,
                "clipped_actions": 0,
                "lost": False,
                "decisions": 2,
                "deadline_misses": 0,
                "solver_failures": 0,
                "fallbacks": 0,
                "oracle_cost": math.nan,
                "train_timesteps": 1000 * (seed + 1),
                "train_samples": 10_000 * (seed + 1),
                "train_wall_s": 60.0,
            },
            "latency_ms": np.array([0.1, 0.2]),
        }
        for seed, costs in per_seed.items()
        for i, cost in enumerate(costs)
    ]
    entry = bench.summarise(results)["envs"][RIGID]["policies"]["ppo"]
    means = [np.mean(c) for c in per_seed.values()]
    assert entry["cost"]["mean"] == pytest.approx(stats.trim_mean(means, 0.25))
    assert entry["cost"]["mean"] == pytest.approx(2.6)  # the 100-cost seed is trimmed
    again = bench.summarise(results)["envs"][RIGID]["policies"]["ppo"]
    assert entry["cost"]["ci95"] == again["cost"]["ci95"]
    assert entry["cost"]["ci95"][0] <= 2.6 <= entry["cost"]["ci95"][1]
    assert entry["train_seeds"] == [0, 1, 2, 3] and entry["episodes"] == 8
    assert entry["training"] == {
        "timesteps": [1000, 2000, 3000, 4000],
        "samples": [10_000, 20_000, 30_000, 40_000],
        "wall_s": [60.0] * 4,
    }
    assert entry["decisions_per_episode"] == 2


def _run_cli(args, capsys):
    argv = sys.argv
    sys.argv = ["benchmark.py", *args]
    try:
        runpy.run_path(str(SCRIPT), run_name="__main__")
    finally:
        sys.argv = argv
    return capsys.readouterr().out


def test_cli_writes_tables_json_and_plots(tmp_path, capsys, agents_root):
    args = ["--envs", RIGID, "--scenarios", "nominal", "perturbed", "--seeds", "2"]
    args += ["--policies", "baseline", "rl", "--workers", "1", "--episode-time", "0.2"]
    args += ["--agents", str(agents_root), "--out", str(tmp_path), "--json", "--no-oracle"]
    out = json.loads(_run_cli(args, capsys))
    policies = out["envs"][RIGID]["policies"]
    assert set(policies) == {"baseline", "ppo"}
    assert policies["baseline"]["episodes"] == 3  # nominal is deterministic: one episode
    assert set(policies["baseline"]["scenarios"]) == {"nominal", "perturbed"}
    for name in ("benchmark.md", "benchmark.csv", "episodes.csv", "benchmark_config.json"):
        assert (tmp_path / name).stat().st_size > 0
    assert json.loads((tmp_path / "benchmark.json").read_text()) == out
    for name in (
        "benchmark_cost.png",
        "benchmark_trajectories.png",
        "benchmark_learning_curves.png",
    ):
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "benchmark.csv").read_text().count("\n") == 1 + 4


def test_cli_without_ray_says_how_to_install_it(capsys):
    try:
        import ray  # noqa: F401
    except ImportError:
        with pytest.raises(SystemExit, match=r"pip install 'tether-rhc\[sweep\]'"):
            _run_cli(["--backend", "ray"], capsys)
    else:
        pytest.skip("ray is installed")


def test_a_run_started_from_another_continues_its_learning_curve_up_to_its_checkpoint(tmp_path):
    from agents.benchmark.plots import earlier_stage_curve, learning_curve, plot_learning_curves

    def run(name, rows, **metadata):
        path = tmp_path / name
        path.mkdir()
        lines = ["timesteps,wall_s,mean_cost,std_cost,samples"]
        lines += [f"{t},1.0,{cost},0.0,{5 * t}" for t, cost in rows]
        (path / "evaluations.csv").write_text("\n".join(lines) + "\n")
        (path / "metadata.json").write_text(
            json.dumps({"env_id": RIGID, "wall_s": 60.0, **metadata})
        )
        return path

    source = run("first", [(10, 90.0), (20, 50.0), (30, 70.0)])
    started = {"path": str(source), "agent_timesteps": 20}
    second = run("second", [(20, 40.0), (30, 20.0)], init_from=started)
    # Only the source's evaluations up to the checkpoint the run started from.
    assert earlier_stage_curve(second) == ([50, 100], [90.0, 50.0])
    assert learning_curve(second) == ([100, 150], [40.0, 20.0])
    assert earlier_stage_curve(source) is None
    specs = [bench.PolicySpec("sac", "rl", algo="sac", path=str(second), train_seed=0)]
    assert plot_learning_curves(specs, {}, tmp_path / "curves.png")
    assert (tmp_path / "curves.png").stat().st_size > 0
