"""Trained agents as policies: :class:`AgentPolicy` and :func:`load_agent`.

A run directory written by :func:`agents.training.train` holds ``model.zip``,
``vecnormalize.pkl`` and ``metadata.json``. The runs shipped with the package live under
:data:`PRETRAINED_DIR` as ``<algo>/<env id with / as _>/seed<k>/`` (agents trained on the
filter's estimates under ``filter/``), and :func:`load_agent` accepts their names from any working
directory and from a non-editable install::

    load_agent("ppo/tether_env_RigidTetherRetrieval-v0/seed0")

torch and stable-baselines3 are imported inside :func:`load_agent`: they take seconds to import.
"""

import csv
import json
import os
from importlib import resources
from pathlib import Path

import numpy as np

from agents.wrappers import HeldAction, centered_action, time_feature

__all__ = [
    "PRETRAINED_DIR",
    "AgentPolicy",
    "action_repeats",
    "load_agent",
    "pretrained_runs",
    "recorded_evaluation",
    "resolve_run",
    "restore_last_checkpoint",
    "ship_selected",
]

#: During training: the best checkpoint on the selection seeds so far. After training: gone,
#: its files are the run's ``model.zip`` and ``vecnormalize.pkl``.
SELECTED_DIR = "selected"
#: After training: the last checkpoint, which a resumed training continues.
LAST_DIR = "last"
_CHECKPOINT_FILES = ("model.zip", "vecnormalize.pkl")

#: The shipped runs, package data of ``agents`` (found through the installed package, so the
#: working directory does not matter).
PRETRAINED_DIR = Path(str(resources.files("agents").joinpath("pretrained")))


def pretrained_runs() -> list[str]:
    """The names of the shipped runs, e.g. ``"ppo/tether_env_RigidTetherRetrieval-v0/seed0"``."""
    return sorted(
        path.parent.relative_to(PRETRAINED_DIR).as_posix()
        for path in PRETRAINED_DIR.glob("**/seed*/metadata.json")
    )


def _move_checkpoint(source: Path, target: Path) -> None:
    target.mkdir(exist_ok=True)
    for name in _CHECKPOINT_FILES:
        if (source / name).exists():
            os.replace(source / name, target / name)


def _promote_checkpoint(run: Path, promoted: str, stash: str) -> None:
    """The checkpoint in ``run/promoted`` becomes the run's, the run's moves to ``run/stash``;
    nothing without a checkpoint to promote."""
    run = Path(run)
    if not (run / promoted / "model.zip").exists():
        return
    _move_checkpoint(run, run / stash)
    _move_checkpoint(run / promoted, run)
    (run / promoted).rmdir()


def ship_selected(run: Path) -> None:
    """End of training: the selected checkpoint (``selected/``) becomes the run's agent and the
    last one moves to ``last/``; nothing without a selected checkpoint."""
    _promote_checkpoint(run, SELECTED_DIR, LAST_DIR)


def restore_last_checkpoint(run: Path) -> None:
    """Undo :func:`ship_selected` before a training resumes: the last checkpoint back in the
    run directory, the selected one back in ``selected/``."""
    _promote_checkpoint(run, LAST_DIR, SELECTED_DIR)


def recorded_evaluation(run: str | Path) -> tuple[int, float]:
    """(decisions, mean cost on the evaluation seeds) that the run recorded for its agent: the
    row of ``evaluations.csv`` of the selected checkpoint, else the last row."""
    run = resolve_run(run)
    metadata = json.loads((run / "metadata.json").read_text())
    with open(run / "evaluations.csv") as handle:
        rows = list(csv.DictReader(handle))
    timesteps = metadata.get("selected", {}).get("timesteps", int(rows[-1]["timesteps"]))
    (row,) = [r for r in rows if int(r["timesteps"]) == timesteps][-1:]
    return int(row["timesteps"]), float(row["mean_cost"])


def resolve_run(run: str | Path) -> Path:
    """The directory of ``run``: a run directory (any path holding a ``metadata.json``) or the name
    of a shipped run relative to :data:`PRETRAINED_DIR`."""
    for path in (Path(run), PRETRAINED_DIR / run):
        if (path / "metadata.json").is_file():
            return path
    shipped = pretrained_runs()
    raise FileNotFoundError(
        f"no agent run {str(run)!r}: not a directory with a metadata.json, nor one of the "
        f"{len(shipped)} shipped runs (e.g. {shipped[0] if shipped else 'none installed'!r}; "
        "agents.policy.pretrained_runs() lists them)"
    )


class AgentPolicy:
    """A trained SB3 model as a policy on the raw environment's observations.

    Applies the time feature (when the agent was trained with it) from its own per-sub-env step
    counters, then the frozen VecNormalize observation statistics, then ``model.predict``, then
    the action centring (when trained with :class:`~agents.wrappers.CenteredAction`).
    """

    def __init__(
        self,
        model,
        obs_mean=None,
        obs_var=None,
        clip_obs=10.0,
        epsilon=1e-8,
        time_feature_steps: int | None = None,
        action_center: float | np.ndarray | None = None,
    ):
        self.model = model
        self.action_center = None if action_center is None else np.asarray(action_center, float)
        self.obs_mean, self.obs_var = obs_mean, obs_var
        self.clip_obs, self.epsilon = clip_obs, epsilon
        self.time_feature_steps = time_feature_steps
        self._steps = np.zeros(0, dtype=np.int64)

    def _features(self, rows, episode_start):
        if len(self._steps) < len(rows):
            self._steps = np.concatenate(
                [self._steps, np.zeros(len(rows) - len(self._steps), np.int64)]
            )
        if episode_start is not None:
            starts = np.broadcast_to(np.asarray(episode_start, bool), (len(rows),))
            self._steps[: len(rows)][starts] = 0
        if self.time_feature_steps is not None:
            feature = time_feature(self._steps[: len(rows)], self.time_feature_steps)
            rows = np.column_stack([rows, feature])
        if self.obs_mean is not None:
            rows = np.clip(
                (rows - self.obs_mean) / np.sqrt(self.obs_var + self.epsilon),
                -self.clip_obs,
                self.clip_obs,
            )
        return rows.astype(np.float32)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        rows = obs[None, :] if single else obs
        features = self._features(rows, episode_start)
        actions, _ = self.model.predict(features, deterministic=deterministic)
        if self.action_center is not None:
            actions = centered_action(actions, self.action_center).astype(actions.dtype)
        self._steps[: len(rows)] += 1
        return (actions[0] if single else actions), state


def load_agent(path: str | Path, *, on_samples: bool = False):
    """Load a run written by :func:`agents.training.train` as an :class:`AgentPolicy`.

    ``path`` is a run directory or the name of a shipped run (see :func:`resolve_run`).

    The agent decides once per step of the environment it was trained on, which holds each
    action for several samples when the run recorded an :class:`agents.wrappers.ActionRepeat`.
    With ``on_samples=True`` the policy is wrapped for the environment's own samples instead
    (``gym.make(env_id)`` without the hold): an :class:`agents.wrappers.HeldAction` per recorded
    hold, so it acts along the same trajectory, deciding every ``repeat`` calls."""
    import pickle

    import torch
    from stable_baselines3 import PPO, SAC, TD3

    torch.set_num_threads(1)
    path = resolve_run(path)
    metadata = json.loads((path / "metadata.json").read_text())
    model = {"ppo": PPO, "sac": SAC, "td3": TD3}[metadata["algo"]].load(
        path / "model.zip", device="cpu"
    )
    mean = var = None
    clip_obs, epsilon = 10.0, 1e-8
    if (path / "vecnormalize.pkl").exists():
        with open(path / "vecnormalize.pkl", "rb") as handle:
            stats = pickle.load(handle)  # a VecNormalize pickled without its venv
        if stats.norm_obs:
            mean, var = stats.obs_rms.mean, stats.obs_rms.var
        clip_obs, epsilon = stats.clip_obs, stats.epsilon
    policy = AgentPolicy(
        model,
        mean,
        var,
        clip_obs,
        epsilon,
        metadata.get("time_feature_steps"),
        metadata.get("action_center"),
    )
    if on_samples:
        for repeat in action_repeats(metadata):
            policy = HeldAction(policy, repeat)
    return policy


def action_repeats(metadata: dict) -> list[int]:
    """The holds (samples per decision) of a run's recorded
    :class:`agents.wrappers.ActionRepeat` wrappers, outermost last; empty without one."""
    return [
        wrapper["agents.wrappers.ActionRepeat"]["repeat"]
        for wrapper in metadata.get("environment_wrappers", [])
        if isinstance(wrapper, dict) and "agents.wrappers.ActionRepeat" in wrapper
    ]
