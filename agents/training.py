"""Training and loading of stable-baselines3 agents for the project's environments.

Hyperparameters live in ``agents/configs/<algo>.yml``, keyed by environment id (rl-zoo layout),
together with the environment arguments and wrappers the agent is trained with. A training run
writes to one directory::

    model.zip          the SB3 model (checkpointed atomically at every evaluation)
    vecnormalize.pkl   VecNormalize statistics (observation and return normalisation)
    replay_buffer.pkl  off-policy algorithms only, for resuming
    evaluations.csv    timesteps (the agent's decisions), wall seconds, mean/std episode cost on
                       the evaluation seeds, samples (environment steps: decisions times the
                       samples each holds, see agents.wrappers.ActionRepeat)
    metadata.json      algorithm, env, seed, timesteps, samples, wall time, command, git revision,
                       the environment-side wrappers (what the agent observes: see
                       agents.wrappers); a resumed run lists the command, revision and
                       final step count of each earlier session (``earlier_sessions``; an
                       off-policy run also whether the session's replay buffer was kept)
    tb/                TensorBoard logs

Running the same command again resumes from the last checkpoint. A configuration with
``init_from: <run directory>`` (``{seed}`` is replaced by the training seed; relative to the
project root) starts from that run's selected model, its normalisation and (off-policy, if the
run kept it) the replay buffer of its last checkpoint, and continues its step count and wall
time, so the training cost reported includes the run it started from. Without the source's
buffer (or, resuming, its own), an off-policy run collects ``learning_starts`` new transitions
before its first update.

:func:`agents.policy.load_agent` returns an :class:`~agents.policy.AgentPolicy`, an SB3-style
``predict`` on the raw environment's observations (it applies the time feature and the frozen
normalisation itself), so the benchmark scores it exactly like the model-based policies.

torch and stable-baselines3 are imported inside the functions: they take 3-4 s to import.
"""

import importlib
import inspect
import json
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np
import yaml

import tether_env  # noqa: F401  (registers the environments)
from agents.policy import AgentPolicy, load_agent, restore_last_checkpoint, ship_selected
from agents.wrappers import AGENT_SIDE_WRAPPERS, CenteredAction, TimeFeature
from tether_env.scenarios import scenario

__all__ = [
    "ALGORITHMS",
    "EVAL_SEEDS",
    "TUNING_SEEDS",
    "AgentConfig",
    "AgentPolicy",
    "check_wrapper_order",
    "load_agent",
    "load_config",
    "make_env",
    "train",
]

ALGORITHMS = ("ppo", "sac", "td3")
PROJECT_ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = PROJECT_ROOT / "agents" / "configs"
#: Published evaluation seeds, disjoint from the training seeds (0, 1, 2, ...).
EVAL_SEEDS = tuple(range(10_000, 10_020))
#: Starts drawn from the training distribution on which hyperparameters are compared
#: (scripts/search.py), disjoint from the training seeds and from :data:`EVAL_SEEDS`.
TUNING_SEEDS = tuple(range(5_000, 5_010))
_ENV_KEYS = (
    "n_timesteps",
    "n_envs",
    "policy",
    "scenario",
    "env_kwargs",
    "wrappers",
    "normalize",
    "init_from",
    "reward_floor",
)


@dataclass
class AgentConfig:
    """One entry of a hyperparameter file. ``env_kwargs`` are complete: those of the named
    ``scenario`` (:mod:`tether_env.scenarios`) updated by the entry's own."""

    algo: str
    env_id: str
    n_timesteps: int
    n_envs: int = 1
    policy: str = "MlpPolicy"
    scenario: str | None = None
    env_kwargs: dict = field(default_factory=dict)
    wrappers: list = field(default_factory=list)
    normalize: dict | bool = False
    init_from: str | None = None
    reward_floor: float | None = None
    hyperparameters: dict = field(default_factory=dict)


def load_config(algo: str, env_id: str, path: str | Path | None = None) -> AgentConfig:
    """The configuration of ``algo`` for ``env_id`` from ``path`` (default agents/configs)."""
    if algo not in ALGORITHMS:
        raise ValueError(f"algo must be one of {ALGORITHMS}, got {algo!r}")
    path = CONFIG_DIR / f"{algo}.yml" if path is None else Path(path)
    with open(path) as handle:
        entries = yaml.safe_load(handle) or {}
    if env_id not in entries:
        raise ValueError(f"{path} has no entry for {env_id!r} (it has {sorted(entries)})")
    entry = dict(entries[env_id])
    env_part = {key: entry.pop(key) for key in _ENV_KEYS if key in entry}
    if "n_timesteps" not in env_part:
        raise ValueError(f"{path}: entry {env_id!r} needs n_timesteps")
    if "scenario" in env_part:
        named = scenario(env_id, env_part["scenario"]).env_kwargs
        env_part["env_kwargs"] = {**named, **env_part.get("env_kwargs", {})}
    return AgentConfig(algo=algo, env_id=env_id, hyperparameters=entry, **env_part)


def _import(dotted: str):
    module, _, name = dotted.rpartition(".")
    return getattr(importlib.import_module(module), name)


def _wrapper_specs(wrappers):
    """(dotted name, kwargs) of each configured wrapper: a name, or {name: {kwargs}}."""
    for wrapper in wrappers:
        if isinstance(wrapper, str):
            yield wrapper, {}
        else:
            ((name, kwargs),) = wrapper.items()
            yield name, dict(kwargs or {})


def environment_wrappers(wrappers) -> list:
    """The configured wrappers that are part of the environment the agent acts on: all but
    the agent-side ones (:data:`agents.wrappers.AGENT_SIDE_WRAPPERS`), which
    :class:`AgentPolicy` reproduces itself."""
    return [
        wrapper
        for wrapper, (name, _) in zip(wrappers, _wrapper_specs(wrappers), strict=True)
        if not issubclass(_import(name), AGENT_SIDE_WRAPPERS)
    ]


def check_wrapper_order(wrappers) -> None:
    """Raise ValueError unless every environment-side wrapper comes before every agent-side
    one: evaluation applies the recorded environment-side wrappers to the environment and
    :class:`AgentPolicy` the agent-side ones on top, so only that order trains the agent on
    what it is evaluated on (a :class:`~agents.wrappers.TimeFeature` outside an
    :class:`~agents.wrappers.ActionRepeat` counts decisions, as the policy does)."""
    agent_side = [
        issubclass(_import(name), AGENT_SIDE_WRAPPERS) for name, _ in _wrapper_specs(wrappers)
    ]
    if any(agent_side[i] and not agent_side[i + 1] for i in range(len(agent_side) - 1)):
        names = [name for name, _ in _wrapper_specs(wrappers)]
        raise ValueError(
            "environment-side wrappers must come before the agent-side ones "
            f"({', '.join(w.__name__ for w in AGENT_SIDE_WRAPPERS)}), got {names}"
        )


def make_env(env_id: str, env_kwargs: dict | None = None, wrappers=()) -> gym.Env:
    """``gym.make`` plus the configured wrappers, applied in order; each is a dotted class name
    or a one-entry mapping ``{dotted name: {keyword arguments}}``."""
    env = gym.make(env_id, **(env_kwargs or {}))
    for name, kwargs in _wrapper_specs(wrappers):
        env = _import(name)(env, **kwargs)
    return env


def _wrapper_attribute(env, wrapper_class, attribute):
    """``attribute`` of the first ``wrapper_class`` in ``env``'s wrapper chain, or None."""
    while isinstance(env, gym.Wrapper):
        if isinstance(env, wrapper_class):
            return getattr(env, attribute)
        env = env.env
    return None


def _evaluation_costs(policy_factory, config, seeds):
    from controllers.evaluation import rollout

    env = make_env(config.env_id, config.env_kwargs, environment_wrappers(config.wrappers))
    costs = [-rollout(env, policy_factory(), seed=seed).episode_return for seed in seeds]
    env.close()
    return np.array(costs)


def _source_run(config: AgentConfig, out: Path, seed: int) -> Path | None:
    """The run a training continues: ``out`` itself when resuming (its ``last/`` checkpoint once
    training has ended and ``model.zip`` holds the selected one: see
    :func:`agents.policy.restore_last_checkpoint`), else the ``init_from`` run
    (whose model, normalisation, step count and wall time it continues), else None."""
    restore_last_checkpoint(out)
    if (out / "model.zip").exists():
        return out
    if config.init_from is None:
        return None
    source = PROJECT_ROOT / config.init_from.format(seed=seed)
    if not (source / "model.zip").exists():
        raise FileNotFoundError(f"init_from: no model.zip in {source}")
    return source


#: Hyperparameters that only steer the optimisation (not the networks' shapes), which a run
#: started from another (``init_from``) takes from its own config.
_TRAINING_KEYS = (
    "learning_rate",
    "clip_range",
    "target_kl",
    "ent_coef",
    "n_epochs",
    "batch_size",
    "gamma",
    "gae_lambda",
)


def linear_schedules(hyperparameters: dict) -> dict:
    """``hyperparameters`` with every ``"lin_<value>"`` string (rl-zoo's notation, e.g.
    ``learning_rate: lin_3e-4``) replaced by SB3's schedule falling linearly from ``value`` at
    the start of training to 0 at its end."""
    from stable_baselines3.common.utils import LinearSchedule

    schedules = {}
    for key, value in hyperparameters.items():
        if isinstance(value, str) and value.startswith("lin_"):
            try:
                start = float(value.removeprefix("lin_"))
            except ValueError:
                raise ValueError(f"{key}: {value!r} is not lin_<number>") from None
            schedules[key] = LinearSchedule(start, 0.0, 1.0)
    return {**hyperparameters, **schedules}


def _model(config: AgentConfig, venv, seed: int, out: Path, source: Path | None):
    """A new SB3 model on ``venv``, or the one of ``source`` (with its replay buffer, if it
    kept one)."""
    from stable_baselines3 import PPO, SAC, TD3
    from stable_baselines3.common.noise import NormalActionNoise

    algorithm = {"ppo": PPO, "sac": SAC, "td3": TD3}[config.algo]
    if source is not None:
        # The observation space's bounds may differ from the source's (estimates instead of
        # states, same shape); the network only depends on the shape.
        custom_objects = {
            "observation_space": venv.observation_space,
            "tensorboard_log": str(out / "tb"),
        }
        if source != out:
            # A run started from another trains with its own config's optimisation settings,
            # not the source's (a lin_ schedule saved with the source would go on from where
            # the source's decay ended).
            hyper = linear_schedules(config.hyperparameters)
            custom_objects |= {key: hyper[key] for key in _TRAINING_KEYS if key in hyper}
        model = algorithm.load(
            source / "model.zip", env=venv, device="cpu", custom_objects=custom_objects
        )
        # The buffer of the source's last checkpoint (a resumed run's own, or the init_from
        # run's): off-policy updates from a near-empty buffer would undo the source's policy
        # before the new experience could steer it.
        if (source / "replay_buffer.pkl").exists():
            model.load_replay_buffer(source / "replay_buffer.pkl")
        elif hasattr(model, "learning_starts"):
            # Without it, the run collects ``learning_starts`` transitions before its first
            # update, as a new run does.
            default = inspect.signature(algorithm).parameters["learning_starts"].default
            warmup = config.hyperparameters.get("learning_starts", default)
            model.learning_starts = model.num_timesteps + warmup
        return model
    hyper = linear_schedules(config.hyperparameters)
    noise_std = hyper.pop("action_noise_std", None)
    if noise_std is not None:
        n_actions = venv.action_space.shape[0]
        hyper["action_noise"] = NormalActionNoise(
            np.zeros(n_actions), noise_std * np.ones(n_actions)
        )
    return algorithm(
        config.policy,
        venv,
        seed=seed,
        device="cpu",
        verbose=0,
        tensorboard_log=str(out / "tb"),
        **hyper,
    )


def _metadata(config: AgentConfig, out: Path, seed: int, eval_seeds, source) -> dict:
    """The run's metadata so far: read back when resuming, else new (continuing the wall time
    of an ``init_from`` source)."""
    path = out / "metadata.json"
    if path.exists():
        return json.loads(path.read_text())
    metadata = {
        "algo": config.algo,
        "env_id": config.env_id,
        "seed": seed,
        "wall_s": 0.0,
        "eval_seeds": list(eval_seeds),
        "config": {
            "n_envs": config.n_envs,
            "env_kwargs": config.env_kwargs,
            "wrappers": config.wrappers,
            "normalize": config.normalize,
            "reward_floor": config.reward_floor,
            "hyperparameters": config.hyperparameters,
        },
    }
    if source is not None:
        started_from = json.loads((source / "metadata.json").read_text())
        metadata["wall_s"] = started_from["wall_s"]
        metadata["samples"] = started_from.get("samples", 0)
        metadata["init_from"] = {
            "path": config.init_from.format(seed=seed),
            "timesteps": started_from["timesteps"],
            "agent_timesteps": started_from.get("selected", {}).get(
                "timesteps", started_from["timesteps"]
            ),
            "samples": started_from.get("samples", 0),
            "wall_s": started_from["wall_s"],
            "replay_buffer": (source / "replay_buffer.pkl").exists(),
        }
    return metadata


def train(
    algo: str,
    env_id: str,
    *,
    seed: int,
    out_dir: str | Path,
    timesteps: int | None = None,
    config_path: str | Path | None = None,
    eval_freq: int = 20_000,
    eval_seeds=EVAL_SEEDS[:5],
    selection_seeds=TUNING_SEEDS[:5],
    progress_bar: bool = True,
) -> Path:
    """Train (or resume) one agent; returns the run directory. See the module docstring.

    At every evaluation the agent is also scored on ``selection_seeds`` (default: tuning seeds,
    drawn from the training distribution and disjoint from the evaluation seeds); the best of
    these checkpoints is the run's agent when training ends (``model.zip``, and
    ``metadata["selected"]``), the last one is kept in ``last/`` for resuming. ``None``: the
    last checkpoint is the agent. A run started from ``init_from`` trains ``n_timesteps`` (or
    ``timesteps``) decisions beyond the source's agent, which is evaluated first and so can be
    the checkpoint selected."""
    import torch
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.callbacks import EvaluateAndCheckpoint, RunRecorder

    torch.set_num_threads(1)
    config = load_config(algo, env_id, config_path)
    check_wrapper_order(config.wrappers)
    total = int(config.n_timesteps if timesteps is None else timesteps)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    venv = make_vec_env(
        lambda: make_env(env_id, config.env_kwargs, config.wrappers),
        n_envs=config.n_envs,
        seed=seed,
    )
    if config.reward_floor is not None:
        from agents.vec_env import RewardFloor

        venv = RewardFloor(venv, config.reward_floor)
    source = _source_run(config, out, seed)
    normalize_kwargs = config.normalize if isinstance(config.normalize, dict) else {}
    if source is not None and config.normalize:
        venv = VecNormalize.load(str(source / "vecnormalize.pkl"), venv)
    elif config.normalize:
        gamma = config.hyperparameters.get("gamma", 0.99)
        venv = VecNormalize(venv, gamma=gamma, **normalize_kwargs)
    vec_normalize = venv if isinstance(venv, VecNormalize) else None
    model = _model(config, venv, seed, out, source)
    metadata = _metadata(config, out, seed, eval_seeds, source)
    if "target_timesteps" not in metadata:
        started_from_source = source is not None and source != out
        metadata["target_timesteps"] = total + (model.num_timesteps if started_from_source else 0)
    elif timesteps is not None:
        metadata["target_timesteps"] = total
    probe = make_env(env_id, config.env_kwargs, config.wrappers)
    selection = None
    if selection_seeds is not None:
        metadata["selection_seeds"] = list(selection_seeds)

        def selection(policy_factory):
            return _evaluation_costs(policy_factory, config, selection_seeds)

    recorder = RunRecorder(
        out,
        model,
        vec_normalize,
        metadata,
        lambda policy_factory: _evaluation_costs(policy_factory, config, eval_seeds),
        _wrapper_attribute(probe, TimeFeature, "max_steps"),
        _wrapper_attribute(probe, CenteredAction, "center"),
        environment_wrappers(config.wrappers),
        selection,
    )
    if source is not None and source != out:
        # The starting agent competes in the checkpoint selection: training on other
        # observations can make it worse (its value function may not fit them).
        recorder.evaluate_and_checkpoint()
    remaining = metadata["target_timesteps"] - model.num_timesteps
    if remaining > 0:
        if source == out:
            # The checkpoints of this session record its own command; keep how the run got here.
            session = {key: metadata.get(key) for key in ("command", "git_revision", "timesteps")}
            if hasattr(model, "replay_buffer"):
                session["replay_buffer_kept"] = (out / "replay_buffer.pkl").exists()
            metadata.setdefault("earlier_sessions", []).append(session)
        model.learn(
            remaining,
            callback=EvaluateAndCheckpoint(recorder, eval_freq),
            progress_bar=progress_bar,
            reset_num_timesteps=source is None,
            tb_log_name=f"{algo}_seed{seed}",
        )
    if recorder.last_evaluated_timesteps() != model.num_timesteps:
        recorder.evaluate_and_checkpoint()
    ship_selected(out)
    venv.close()
    return out
