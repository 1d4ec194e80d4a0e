"""RL agents: configs, the time-feature wrapper, resumable training and the loaded policy."""

import importlib.util
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from agents.training import (
    ALGORITHMS,
    CONFIG_DIR,
    EVAL_SEEDS,
    TUNING_SEEDS,
    environment_wrappers,
    linear_schedules,
    load_agent,
    load_config,
    make_env,
    train,
)
from agents.wrappers import CenteredAction, FilteredObservation, TimeFeature, centered_action

RIGID = "tether_env/RigidTetherRetrieval-v0"
FLEXIBLE = "tether_env/FlexibleTetherRetrieval-v0"
F15 = "tether_env/F15Fault-v0"


@pytest.mark.parametrize("algo", ALGORITHMS)
def test_every_algorithm_has_a_config_for_the_tether_envs(algo):
    for env_id in (RIGID, "tether_env/FlexibleTetherRetrieval-v0"):
        config = load_config(algo, env_id)
        assert config.n_timesteps > 0 and config.policy == "MlpPolicy"
        env = make_env(env_id, config.env_kwargs, config.wrappers)
        assert env.observation_space.shape == (5,)  # state + time feature
        # One decision per 10 samples: 126 per 2-orbit episode of 1,257 samples.
        assert env.get_wrapper_attr("max_steps") == 126


@pytest.mark.parametrize("algo", ALGORITHMS)
def test_every_algorithm_has_a_config_for_the_f15_on_the_estimate_layout(algo):
    config = load_config(algo, F15)
    env = make_env(F15, config.env_kwargs, config.wrappers)
    # 16 flight states + k, b of both stabilator halves (the filter's layout) + time feature.
    assert env.observation_space.shape == (21,)
    assert environment_wrappers(config.wrappers) == [
        "controllers.f15.PrivilegedObservation",
        {"agents.wrappers.ActionRepeat": {"repeat": 5}},
    ]


def test_filter_configs_train_on_estimates_of_the_measurement_envs():
    for env_id in (RIGID, FLEXIBLE):
        config = load_config("ppo", env_id, CONFIG_DIR / "filter" / "ppo.yml")
        assert config.env_kwargs["observation"] == "measurement"
        assert environment_wrappers(config.wrappers) == [
            "agents.wrappers.FilteredObservation",
            {"agents.wrappers.ActionRepeat": {"repeat": 10}},
        ]
        env = make_env(env_id, config.env_kwargs, config.wrappers)
        assert env.observation_space.shape == (5,)  # the estimate + time feature


def test_unknown_entries_raise():
    with pytest.raises(ValueError, match="algo"):
        load_config("dqn", RIGID)
    with pytest.raises(ValueError, match="no entry"):
        load_config("ppo", "CartPole-v1")


def test_time_feature_counts_down_to_zero_at_the_time_limit():
    env = TimeFeature(gym.make(RIGID, episode_time=0.05))
    obs, _ = env.reset(seed=0)
    assert obs[-1] == 1.0 and env.observation_space.contains(obs)
    features = [obs[-1]]
    done = False
    while not done:
        obs, _, terminated, truncated, _ = env.step(np.zeros(1, np.float32))
        features.append(obs[-1])
        done = terminated or truncated
    np.testing.assert_allclose(features, np.linspace(1.0, 0.0, env.max_steps + 1), atol=1e-6)


def test_training_resumes_and_the_loaded_policy_matches_the_model(tmp_path):
    run = tmp_path / "ppo"
    config = tmp_path / "ppo.yml"
    config.write_text(
        f"{RIGID}:\n  n_timesteps: 1024\n  n_envs: 1\n  n_steps: 512\n  batch_size: 128\n"
        "  env_kwargs: {episode_time: 1.0}\n  wrappers:\n    - agents.wrappers.TimeFeature\n"
        "    - agents.wrappers.CenteredAction: {center: -0.25}\n"
        "  normalize: {norm_obs: true, norm_reward: true}\n"
    )
    kwargs = dict(
        seed=3,
        out_dir=run,
        config_path=config,
        eval_freq=512,
        eval_seeds=EVAL_SEEDS[:1],
        progress_bar=False,
    )
    train("ppo", RIGID, timesteps=1024, **kwargs)
    first = json.loads((run / "metadata.json").read_text())
    assert first["timesteps"] >= 1024 and first["seed"] == 3
    train("ppo", RIGID, timesteps=2048, **kwargs)  # resumes from the checkpoint
    second = json.loads((run / "metadata.json").read_text())
    assert second["timesteps"] >= 2048 and second["wall_s"] > first["wall_s"]
    earlier = {key: first[key] for key in ("command", "git_revision", "timesteps")}
    assert second["earlier_sessions"] == [earlier]
    rows = (run / "evaluations.csv").read_text().splitlines()
    assert rows[0] == "timesteps,wall_s,mean_cost,std_cost,samples"
    steps = [int(r.split(",")[0]) for r in rows[1:]]
    assert steps == sorted(steps) and len(set(steps)) == len(steps)
    # No hold: one sample per decision, counted across the resumed session.
    assert [int(r.split(",")[4]) for r in rows[1:]] == steps and second["samples"] == steps[-1]
    # The agent is the checkpoint that scored best on the selection (tuning) seeds, the last
    # one is kept for resuming; the recorded evaluation is the selected checkpoint's.
    from agents.policy import recorded_evaluation
    from controllers.evaluation import rollout

    selected = second["selected"]
    assert selected["timesteps"] in steps and second["selection_seeds"] == list(TUNING_SEEDS[:5])
    assert (run / "last" / "model.zip").exists() and not (run / "selected").exists()
    timesteps, recorded = recorded_evaluation(run)
    assert timesteps == selected["timesteps"] and recorded == selected["eval_cost"]
    env = make_env(RIGID, {"episode_time": 1.0})
    replayed = -rollout(env, load_agent(run), seed=EVAL_SEEDS[0]).episode_return
    assert replayed == pytest.approx(recorded, rel=1e-5)

    policy = load_agent(run)
    # The same decision as the SB3 model on the VecNormalize-d, time-featured observation.
    import pickle

    with open(run / "vecnormalize.pkl", "rb") as handle:
        stats = pickle.load(handle)
    obs = np.array([0.1, -0.02, 0.9, 0.01])
    features = np.append(obs, 1.0)
    normalised = np.clip(
        (features - stats.obs_rms.mean) / np.sqrt(stats.obs_rms.var + stats.epsilon),
        -stats.clip_obs,
        stats.clip_obs,
    )
    raw, _ = policy.model.predict(normalised.astype(np.float32), deterministic=True)
    action, _ = policy.predict(obs, episode_start=True)
    np.testing.assert_allclose(action, centered_action(raw, -0.25), rtol=1e-6)


def test_the_reward_floor_bounds_what_the_learner_sees_not_what_it_is_scored_on(tmp_path):
    """Every training reward clipped (floor -1e-9) while the evaluations stay the episode's
    own cost: the recorded evaluation equals an unclipped replay of the saved agent."""
    from controllers.evaluation import rollout

    config = tmp_path / "ppo.yml"
    config.write_text(
        f"{RIGID}:\n  n_timesteps: 256\n  n_envs: 1\n  n_steps: 128\n  batch_size: 64\n"
        "  env_kwargs: {episode_time: 0.5}\n  reward_floor: -1.0e-9\n"
    )
    run = train(
        "ppo", RIGID, seed=0, out_dir=tmp_path / "run", config_path=config, eval_freq=256,
        eval_seeds=EVAL_SEEDS[:1], progress_bar=False,
    )  # fmt: skip
    metadata = json.loads((run / "metadata.json").read_text())
    assert metadata["config"]["reward_floor"] == -1e-9
    recorded = float((run / "evaluations.csv").read_text().splitlines()[-1].split(",")[2])
    env = make_env(RIGID, {"episode_time": 0.5})
    replayed = -rollout(env, load_agent(run), seed=EVAL_SEEDS[0]).episode_return
    assert recorded == pytest.approx(replayed, rel=1e-5)
    assert replayed > 1e-3  # far above what the clipped rewards could add up to


def test_centered_action_is_a_monotone_bijection_through_the_center():
    a = np.linspace(-1.0, 1.0, 201)
    b = centered_action(a, -0.25)
    assert b[0] == -1.0 and b[100] == -0.25 and b[-1] == 1.0
    assert np.all(np.diff(b) > 0)
    env = CenteredAction(gym.make(RIGID), center=-0.25)
    tension = env.unwrapped.action_to_tension(env.action(np.zeros(1)))
    assert tension[0] == pytest.approx(3.0)  # the hold tension at Lambda = 1


def test_trim_centred_action_maps_zero_onto_the_trim_action():
    env = CenteredAction(gym.make(F15), center="trim")
    trim = env.unwrapped.action_trim
    np.testing.assert_allclose(env.action(np.zeros(4)), trim, rtol=1e-7)
    np.testing.assert_array_equal(env.action(np.ones(4)), np.ones(4))
    np.testing.assert_array_equal(env.action(-np.ones(4)), -np.ones(4))
    with pytest.raises(ValueError, match="shape"):
        CenteredAction(gym.make(F15), center=[0.1, 0.2])
    with pytest.raises(ValueError, match="action_trim"):
        CenteredAction(gym.make(RIGID), center="trim")
    with pytest.raises(ValueError, match="inside"):
        CenteredAction(gym.make(RIGID), center=1.0)


class _LinearLaw:
    """A fixed feedback law on the estimate (theta, theta', Lambda, Lambda')."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        x = np.asarray(observation)[:4]
        action = np.clip(-0.25 + 2.0 * (x[2] - 1.0) - 0.5 * x[3] + 0.3 * x[1], -1.0, 1.0)
        return np.array([action], np.float32), state


def test_filtered_observation_gives_the_estimates_filter_in_the_loop_gives():
    from controllers.evaluation import rollout
    from controllers.in_the_loop import FilterInTheLoop
    from controllers.tether import tether_filter_factory

    kwargs = dict(observation="measurement", episode_time=0.2, initial_state_std=[0.1] * 4)
    trained_view = FilteredObservation(gym.make(RIGID, **kwargs))
    direct = rollout(trained_view, _LinearLaw(), seed=4)
    env = gym.make(RIGID, **kwargs)
    looped = rollout(env, FilterInTheLoop(_LinearLaw(), tether_filter_factory(env)), seed=4)
    assert len(direct.actions) > 10
    np.testing.assert_array_equal(np.array(direct.actions), np.array(looped.actions))
    assert direct.episode_return == looped.episode_return
    assert trained_view.stats.updates == len(direct.actions) + 1
    assert trained_view.stats.fallbacks == 0


def test_an_agent_trained_on_the_f15_acts_on_the_privileged_layout_about_the_trim(tmp_path):
    config = tmp_path / "f15.yml"
    entry = load_config("ppo", F15)
    config.write_text(
        f"{F15}:\n  n_timesteps: 128\n  n_envs: 1\n  n_steps: 64\n  batch_size: 32\n"
        "  env_kwargs: {observation: state, episode_time: 1.0}\n"
        f"  wrappers: {json.dumps(entry.wrappers)}\n  normalize: {{norm_obs: true}}\n"
    )
    run = train(
        "ppo",
        F15,
        seed=0,
        out_dir=tmp_path / "run",
        config_path=config,
        eval_freq=128,
        eval_seeds=EVAL_SEEDS[:1],
        progress_bar=False,
    )
    metadata = json.loads((run / "metadata.json").read_text())
    assert metadata["environment_wrappers"] == entry.wrappers[:2]  # the layout and the hold
    assert metadata["time_feature_steps"] == 50 // 5  # decisions of 5 samples in 1 s
    policy = load_agent(run)
    env = make_env(F15, {"observation": "state", "episode_time": 1.0}, entry.wrappers[:2])
    observation, _ = env.reset(seed=0)
    features = policy._features(observation[None], [True])  # the step counter starts at 0
    raw, _ = policy.model.predict(features, deterministic=True)
    action, _ = policy.predict(observation, episode_start=True)
    np.testing.assert_allclose(action, centered_action(raw[0], env.unwrapped.action_trim), 1e-6)


def test_a_run_started_from_another_continues_its_agent_steps_and_wall_time(tmp_path):
    state_config = tmp_path / "state.yml"
    state_config.write_text(
        f"{RIGID}:\n  n_timesteps: 256\n  n_envs: 1\n  n_steps: 128\n  batch_size: 64\n"
        "  env_kwargs: {episode_time: 0.2}\n  wrappers: [agents.wrappers.TimeFeature]\n"
        "  normalize: {norm_obs: true}\n  learning_rate: lin_3e-4\n"
    )
    kwargs = dict(eval_freq=10**6, eval_seeds=EVAL_SEEDS[:1], progress_bar=False)
    source = train(
        "ppo", RIGID, seed=1, out_dir=tmp_path / "seed1", config_path=state_config, **kwargs
    )
    estimate_config = tmp_path / "estimates.yml"
    estimate_config.write_text(
        f"{RIGID}:\n  n_timesteps: 256\n  init_from: {tmp_path / 'seed'}{{seed}}\n  n_envs: 1\n"
        "  n_steps: 128\n  batch_size: 64\n  learning_rate: 0.0001\n"
        "  env_kwargs: {episode_time: 0.2, observation: measurement}\n"
        "  wrappers: [agents.wrappers.FilteredObservation, agents.wrappers.TimeFeature]\n"
        "  normalize: {norm_obs: true}\n"
    )
    # With no steps to add, the continued run is the source agent itself.
    run = train(
        "ppo",
        RIGID,
        seed=1,
        out_dir=tmp_path / "same",
        config_path=estimate_config,
        timesteps=0,
        **kwargs,
    )
    first, copy = load_agent(source), load_agent(run)
    observation = np.array([0.05, -0.01, 0.95, 0.0])
    np.testing.assert_array_equal(
        first.predict(observation, episode_start=True)[0],
        copy.predict(observation, episode_start=True)[0],
    )
    run = train(
        "ppo", RIGID, seed=1, out_dir=tmp_path / "more", config_path=estimate_config, **kwargs
    )
    before = json.loads((source / "metadata.json").read_text())
    after = json.loads((run / "metadata.json").read_text())
    assert after["init_from"]["timesteps"] == before["timesteps"] == 256
    # n_timesteps (256) decisions beyond the source's agent.
    assert after["timesteps"] == after["init_from"]["agent_timesteps"] + 256 == 512
    assert after["wall_s"] > before["wall_s"]
    assert after["environment_wrappers"] == ["agents.wrappers.FilteredObservation"]
    # The source's agent is evaluated before training on, a candidate for the selection.
    curve = np.loadtxt(run / "evaluations.csv", delimiter=",", skiprows=1, ndmin=2)
    assert curve[:, 0].tolist() == [256, 512]
    # The source decays its learning rate; the continued run trains at its own config's rate.
    from stable_baselines3 import PPO

    assert PPO.load(source / "model.zip").lr_schedule(0.5) == pytest.approx(1.5e-4)
    assert PPO.load(run / "model.zip").lr_schedule(0.5) == pytest.approx(1e-4)
    with pytest.raises(FileNotFoundError, match="init_from"):
        train("ppo", RIGID, seed=2, out_dir=tmp_path / "x", config_path=estimate_config, **kwargs)


#: A tiny SAC entry whose first update waits for 16 transitions.
_TINY_SAC = (
    "  n_envs: 1\n  env_kwargs: {episode_time: 0.2}\n  learning_starts: 16\n"
    "  batch_size: 16\n  buffer_size: 1000\n  policy_kwargs: {net_arch: [8]}\n"
)
_TINY_RUN = dict(eval_freq=10**6, eval_seeds=EVAL_SEEDS[:1], progress_bar=False)


def _tiny_sac_run(tmp_path, name: str, entry: str, config="first.yml", **kwargs) -> Path:
    config_path = tmp_path / config
    config_path.write_text(f"{RIGID}:\n{entry}{_TINY_SAC}")
    return train(
        "sac",
        RIGID,
        seed=1,
        out_dir=tmp_path / name,
        config_path=config_path,
        **_TINY_RUN,
        **kwargs,
    )


def _continuing(tmp_path, decisions: int) -> str:
    """The entry of a run started from ``tmp_path/seed1`` for ``decisions`` more decisions."""
    return f"  n_timesteps: {decisions}\n  init_from: {tmp_path / 'seed'}{{seed}}\n"


def test_an_off_policy_run_started_from_another_takes_over_its_replay_buffer(tmp_path):
    import pickle

    source = _tiny_sac_run(tmp_path, "seed1", "  n_timesteps: 48\n")
    run = _tiny_sac_run(tmp_path, "next", _continuing(tmp_path, 0), config="then.yml")
    buffers = [pickle.loads((r / "replay_buffer.pkl").read_bytes()) for r in (source, run)]
    assert buffers[0].pos == buffers[1].pos == 48
    np.testing.assert_array_equal(buffers[0].observations, buffers[1].observations)
    assert json.loads((run / "metadata.json").read_text())["init_from"]["replay_buffer"]


@pytest.mark.parametrize("how", ["init_from", "resume"])
def test_an_off_policy_run_without_a_replay_buffer_waits_for_learning_starts(tmp_path, how):
    from stable_baselines3 import SAC

    source = _tiny_sac_run(tmp_path, "seed1", "  n_timesteps: 48\n")
    for buffer in source.rglob("replay_buffer.pkl"):
        buffer.unlink()
    updates = SAC.load(source / "last" / "model.zip", device="cpu")._n_updates
    if how == "resume":
        run = _tiny_sac_run(tmp_path, "seed1", "  n_timesteps: 48\n", timesteps=72)
        (session,) = json.loads((run / "metadata.json").read_text())["earlier_sessions"]
        assert session["replay_buffer_kept"] is False
    else:
        run = _tiny_sac_run(tmp_path, "next", _continuing(tmp_path, 24), config="then.yml")
        assert not json.loads((run / "metadata.json").read_text())["init_from"]["replay_buffer"]
    # 24 new transitions, the first 16 collected before any update: 8 updates, not 24
    # (``last/`` holds the final checkpoint; model.zip the selected one).
    assert SAC.load(run / "last" / "model.zip", device="cpu")._n_updates == updates + 8


def test_lin_strings_become_schedules_falling_linearly_to_zero():
    hyper = linear_schedules({"learning_rate": "lin_3e-4", "clip_range": 0.2, "policy": "lin"})
    schedule = hyper["learning_rate"]
    # SB3 passes the progress remaining: 1 at the start of training, 0 at its end.
    assert [schedule(p) for p in (1.0, 0.25, 0.0)] == pytest.approx([3e-4, 7.5e-5, 0.0])
    assert hyper["clip_range"] == 0.2 and hyper["policy"] == "lin"
    with pytest.raises(ValueError, match="lin_<number>"):
        linear_schedules({"learning_rate": "lin_fast"})


def test_training_seeds_as_parallel_tasks_give_the_same_agents_on_every_backend(tmp_path):
    from script_loading import load_script

    config = tmp_path / "tiny.yml"
    config.write_text(
        f"{RIGID}:\n  n_timesteps: 512\n  n_envs: 1\n  n_steps: 256\n  batch_size: 64\n"
        "  env_kwargs: {episode_time: 0.5}\n"
    )
    train_script = load_script("train.py")
    backends = ["local"] + (["ray"] if importlib.util.find_spec("ray") else [])
    costs = {}
    for backend in backends:
        out = tmp_path / backend
        train_script.main(
            [
                "--algo",
                "ppo",
                "--env",
                RIGID,
                "--seed",
                "0",
                "1",
                "--config",
                str(config),
                "--out",
                str(out),
                "--eval-freq",
                "512",
                "--eval-episodes",
                "1",
                "--backend",
                backend,
                "--no-progress",
            ]
        )
        costs[backend] = [
            (out / f"seed{s}" / "evaluations.csv").read_text().splitlines()[-1].split(",")[2]
            for s in (0, 1)
        ]
    assert costs["local"][0] != costs["local"][1]  # the seeds differ
    for backend in backends:
        assert costs[backend] == costs["local"]
