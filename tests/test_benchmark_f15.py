"""The head-to-head benchmark on the F-15: every policy kind, the script's controllers, reports."""

import itertools
import json
import math

import numpy as np
import pytest
from script_loading import load_script
from tiny_agents import train_tiny_ppo

import agents.benchmark as bench
from agents.benchmark.families.f15 import F15_METRICS
from agents.training import EVAL_SEEDS
from tether_env.scenarios import F15_FAULTS as FAULTS

F15 = bench.F15_ID
EPISODE_S, ONSET_S = 2.0, 1.0  # 100 decisions, the fault from the 51st on
SHORT = {name: bench.f15_scenario(name, episode_time=EPISODE_S, onset=ONSET_S) for name in FAULTS}
SEEDS = EVAL_SEEDS[:2]
# The F-15 kind of each controller of scripts/f15_control.py.
SCRIPT_CONTROLLERS = {"rhc": "oracle_rhc", "rhc+filter": "adaptive_rhc", "baseline": "lqr"}


@pytest.fixture(scope="module")
def agents_root(tmp_path_factory):
    """A tiny PPO agent (256 steps) on the privileged observation, in the pretrained layout
    <root>/ppo/<env>/seed0: the layout of agents/configs, without the action centring."""
    return train_tiny_ppo(
        tmp_path_factory.mktemp("pretrained"),
        F15,
        "  n_envs: 1\n  n_steps: 128\n  batch_size: 64\n  n_epochs: 1\n"
        f"  env_kwargs: {json.dumps(SHORT['hard_over'].env_kwargs)}\n  wrappers:\n"
        "    - controllers.f15.PrivilegedObservation\n"
        "    - agents.wrappers.TimeFeature: {max_steps: 100}\n"
        "  normalize: {norm_obs: true, norm_reward: false}\n",
        timesteps=256,
    )


def _specs(agents_root):
    rhc = bench.PolicySpec("rhc", "rhc")
    (agent,) = bench.discover_agents(F15, agents_root)
    baseline = bench.PolicySpec("baseline", "baseline")
    return [rhc, bench.with_filter(rhc), baseline, agent, bench.with_filter(agent)]


@pytest.fixture(scope="module")
def every_kind(agents_root):
    """Every kind on every fault, 2 seeds, 2 s episodes with the fault at 1 s."""
    tasks = bench.episode_tasks([F15], SHORT.values(), {F15: _specs(agents_root)}, SEEDS)
    return tasks, bench.run_tasks(tasks, workers=1, progress=False)


def _records(results, **match):
    return [r["record"] for r in results if all(r["record"][k] == v for k, v in match.items())]


def test_every_kind_runs_on_the_f15_with_its_metrics(every_kind):
    tasks, results = every_kind
    assert {t.policy.kind for t in tasks} == set(bench.KINDS)
    assert len(results) == len(bench.KINDS) * len(FAULTS) * len(SEEDS)
    for result in results:
        record = result["record"]
        assert record["steps"] == 100 and len(result["latency_ms"]) == 100
        assert math.isfinite(record["cost"]) and record["cost"] > 0
        assert record["fault_onset_s"] == ONSET_S
        assert not record["lost"] and record["termination_reason"] == "episode_end"
        assert record["loss_of_control"] is False
        assert record["cost_pre_fault"] > 0 and record["cost_post_fault"] > 0
        assert record["success"] == math.isfinite(record["recovery_s"])
        assert record["solver_failures"] == 0 and record["fallbacks"] == 0
    for kind in ("rhc", "rhc+filter"):  # the fault-adaptive controller recovers at once
        assert all(r["success"] for r in _records(results, kind=kind))
    for seed in SEEDS:  # the hard-over: the fault-unaware LQR is far worse after the onset
        (rhc,) = _records(results, kind="rhc+filter", scenario="hard_over", seed=seed)
        (lqr,) = _records(results, kind="baseline", scenario="hard_over", seed=seed)
        assert lqr["cost_post_fault"] > 5 * rhc["cost_post_fault"] and not lqr["success"]
    # Behind the SR-UKF a policy acts on noisy estimates, not the truth.
    for kind, scenario, seed in itertools.product(("rhc", "rl"), SHORT, SEEDS):
        (truth,) = _records(results, kind=kind, scenario=scenario, seed=seed)
        (estimates,) = _records(results, kind=f"{kind}+filter", scenario=scenario, seed=seed)
        assert estimates["cost"] != truth["cost"]


def test_kinds_are_the_controllers_of_the_f15_control_script(every_kind):
    """Same seed, same fault: the benchmark's rhc, rhc+filter and baseline episodes are the
    script's oracle_rhc, adaptive_rhc and lqr episodes, figure for figure."""
    _, results = every_kind
    script = load_script("f15_control.py")
    for kind, controller in SCRIPT_CONTROLLERS.items():
        figures, _ = script.run_controller(
            controller, "hard_over", SEEDS[:1], EPISODE_S, (ONSET_S, ONSET_S)
        )
        (ours,) = _records(results, kind=kind, scenario="hard_over", seed=SEEDS[0])
        (theirs,) = figures["per_seed"]
        for key in ("cost_pre_fault", "cost_post_fault", "effort", "recovery_s"):
            expected = math.nan if theirs[key] is None else theirs[key]  # not recovered
            assert ours[key] == pytest.approx(expected, rel=1e-12, nan_ok=True), key


def test_same_seeds_give_identical_f15_records(every_kind):
    tasks, results = every_kind
    first = [
        i for i, t in enumerate(tasks) if t.scenario.name == "hard_over" and t.seed == SEEDS[0]
    ]
    again = bench.run_tasks([tasks[i] for i in first], workers=1, progress=False)
    assert [bench.deterministic_part(r["record"]) for r in again] == [
        bench.deterministic_part(results[i]["record"]) for i in first
    ]
    traj = {r["record"]["kind"]: r["trajectory"]["state"] for r in again}
    np.testing.assert_array_equal(traj["rhc"][0], traj["rl+filter"][0])  # common start


def test_f15_summary_tables_and_plots(every_kind, tmp_path):
    _, results = every_kind
    summary = json.loads(bench.to_json(bench.summarise(results)))
    policies = summary["envs"][F15]["policies"]
    assert set(policies) == {"rhc", "rhc+filter", "baseline", "ppo", "ppo+filter"}
    for name, entry in policies.items():
        assert entry["kind"] in bench.KINDS and entry["episodes"] == len(FAULTS) * len(SEEDS)
        assert set(entry["scenarios"]) == set(FAULTS)
        assert set(entry["latency_ms"]) == {"median", "p95", "max"}
        assert set(F15_METRICS) <= set(entry) and entry["loss_of_control"] == 0.0
        assert "oracle_gap" not in entry  # the F-15 family has no oracle
        assert ("cost_minus_rhc" in entry) == (name != "rhc")
    table = bench.markdown_table(bench.summarise(results))
    assert "recovery [s]" in table and "final dΛ" not in table
    bench.write_csv(bench.summary_rows(bench.summarise(results)), tmp_path / "summary.csv")
    header = (tmp_path / "summary.csv").read_text().splitlines()[0].split(",")
    assert set(F15_METRICS) <= set(header)
    bench.plot_trajectories(results, tmp_path / "trajectories.png")
    assert (tmp_path / "trajectories.png").read_bytes()[:4] == b"\x89PNG"


def test_cli_benchmarks_the_f15_on_its_own_scenarios(tmp_path, capsys):
    args = ["--envs", F15, "--policies", "rhc", "--seeds", "1", "--episode-time", "0.4"]
    args += ["--workers", "1", "--out", str(tmp_path), "--json", "--no-plots"]
    load_script("benchmark.py").main(args)
    out = json.loads(capsys.readouterr().out)
    (entry,) = out["envs"][F15]["policies"].values()
    assert set(entry["scenarios"]) == set(FAULTS) and entry["episodes"] == len(FAULTS)
    config = json.loads((tmp_path / "benchmark_config.json").read_text())
    assert config["episode_kwargs"] == {F15: {"episode_time": 0.4}}
    assert "recovery_s" in (tmp_path / "episodes.csv").read_text().splitlines()[0]
    with pytest.raises(SystemExit, match="unknown scenarios"):
        load_script("benchmark.py").main(["--envs", F15, "--scenarios", "nominal"])
