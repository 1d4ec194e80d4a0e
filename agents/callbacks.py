"""What a training run writes while it learns: evaluations, checkpoints and metadata.

:class:`RunRecorder` owns a run directory (see :mod:`agents.training`): it scores the current
model on the evaluation seeds, appends the score to ``evaluations.csv`` and checkpoints the
model, the normalisation, the replay buffer and ``metadata.json`` atomically, so an interrupted
run resumes from its last evaluation. With selection seeds it also keeps the checkpoint that
scored best on them (``selected/``), which becomes the run's agent when training ends.
:class:`EvaluateAndCheckpoint` calls it every ``eval_freq`` environment steps from inside
``model.learn``.

Importing this module imports stable-baselines3 (and torch).
"""

import csv
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from agents.policy import SELECTED_DIR, AgentPolicy

__all__ = ["EvaluateAndCheckpoint", "RunRecorder"]


def _git_revision() -> str | None:
    try:
        return subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
            cwd=Path(__file__).resolve().parent,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def _atomic_save(save, path: Path):
    """Write through ``save(temporary_path)`` and rename: a checkpoint is never half written."""
    temporary = path.with_name(path.name + ".tmp")
    save(temporary)
    # SB3 appends .zip to a model path that lacks it.
    written = temporary if temporary.exists() else temporary.with_name(temporary.name + ".zip")
    os.replace(written, path)


class RunRecorder:
    """Evaluations and checkpoints of one run directory.

    Parameters
    ----------
    out : Path
        The run directory.
    model : stable_baselines3 algorithm
        The model being trained.
    vec_normalize : VecNormalize or None
        Its normalisation wrapper, saved with it and frozen into the evaluated policy.
    metadata : dict
        ``metadata.json`` so far (updated and written at every checkpoint).
    evaluation_costs : callable
        ``evaluation_costs(policy_factory) -> array`` of episode costs on the evaluation seeds.
    time_feature_steps, action_center
        The agent-side wrappers' settings, recorded and reproduced by the evaluated policy.
    environment_wrappers : list
        The environment-side wrappers, recorded in the metadata.
    selection_costs : callable, optional
        ``selection_costs(policy_factory) -> array`` of episode costs on the selection seeds:
        the checkpoint with the lowest mean is saved to ``selected/`` and described in
        ``metadata["selected"]`` (see :func:`agents.policy.ship_selected`).
    """

    def __init__(
        self,
        out: Path,
        model,
        vec_normalize,
        metadata: dict,
        evaluation_costs: Callable,
        time_feature_steps: int | None,
        action_center,
        environment_wrappers: Sequence,
        selection_costs: Callable | None = None,
    ):
        self.out, self.model, self.vec_normalize = out, model, vec_normalize
        self.selection_costs = selection_costs
        self.metadata = metadata
        self.evaluation_costs = evaluation_costs
        self.time_feature_steps, self.action_center = time_feature_steps, action_center
        self.environment_wrappers = list(environment_wrappers)
        self._started = time.perf_counter()
        self._wall_before = metadata["wall_s"]
        #: Samples of the environment stepped so far: decisions times the samples each held
        #: (:class:`agents.wrappers.ActionRepeat`), earlier sessions and the source included.
        self.samples = int(metadata.get("samples", 0))

    def wall_s(self) -> float:
        """Training wall time of the run so far, earlier sessions (and its source) included."""
        return self._wall_before + time.perf_counter() - self._started

    def policy(self) -> AgentPolicy:
        """The current model as a policy, its normalisation frozen."""
        stats = self.vec_normalize
        obs_rms = stats.obs_rms if stats is not None and stats.norm_obs else None
        return AgentPolicy(
            self.model,
            None if obs_rms is None else obs_rms.mean.copy(),
            None if obs_rms is None else obs_rms.var.copy(),
            stats.clip_obs if stats is not None else 10.0,
            stats.epsilon if stats is not None else 1e-8,
            self.time_feature_steps,
            self.action_center,
        )

    def _save_agent(self, directory: Path) -> None:
        directory.mkdir(exist_ok=True)
        _atomic_save(lambda p: self.model.save(p), directory / "model.zip")
        if self.vec_normalize is not None:
            _atomic_save(lambda p: self.vec_normalize.save(str(p)), directory / "vecnormalize.pkl")

    def checkpoint(self) -> None:
        """Save the model, the normalisation, the replay buffer and the metadata."""
        model, out = self.model, self.out
        self._save_agent(out)
        if hasattr(model, "save_replay_buffer"):
            _atomic_save(lambda p: model.save_replay_buffer(p), out / "replay_buffer.pkl")
        center = self.action_center
        self.metadata.update(
            timesteps=int(model.num_timesteps),
            samples=self.samples,
            wall_s=self.wall_s(),
            command=" ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
            git_revision=_git_revision(),
            time_feature_steps=self.time_feature_steps,
            action_center=np.asarray(center).tolist() if center is not None else None,
            environment_wrappers=self.environment_wrappers,
        )
        text = json.dumps(self.metadata, indent=2)
        _atomic_save(lambda p: p.write_text(text), out / "metadata.json")

    def last_evaluated_timesteps(self) -> int | None:
        """The step count of the last row of ``evaluations.csv`` (None before the first)."""
        path = self.out / "evaluations.csv"
        if not path.exists():
            return None
        last = path.read_text().strip().splitlines()[-1]
        return int(last.split(",")[0]) if last[0].isdigit() else None

    def evaluate_and_checkpoint(self) -> np.ndarray:
        """Score the current model, append the row to ``evaluations.csv``, checkpoint."""
        costs = self.evaluation_costs(self.policy)
        path = self.out / "evaluations.csv"
        new_file = not path.exists()
        with open(path, "a", newline="") as handle:
            writer = csv.writer(handle)
            if new_file:
                writer.writerow(["timesteps", "wall_s", "mean_cost", "std_cost", "samples"])
            writer.writerow(
                [
                    self.model.num_timesteps,
                    f"{self.wall_s():.2f}",
                    f"{costs.mean():.6g}",
                    f"{costs.std():.6g}",
                    self.samples,
                ]
            )
        if self.selection_costs is not None:
            tuning_cost = float(self.selection_costs(self.policy).mean())
            best = self.metadata.get("selected")
            if best is None or tuning_cost < best["selection_cost"]:
                self._save_agent(self.out / SELECTED_DIR)
                self.metadata["selected"] = {
                    "timesteps": int(self.model.num_timesteps),
                    "samples": self.samples,
                    "wall_s": self.wall_s(),
                    "selection_cost": tuning_cost,
                    "eval_cost": float(f"{costs.mean():.6g}"),
                }
        self.checkpoint()
        return costs


class EvaluateAndCheckpoint(BaseCallback):
    """Every ``eval_freq`` environment steps (decisions, when the environment holds its actions):
    score on the evaluation seeds, log, checkpoint; count the samples stepped."""

    def __init__(self, recorder: RunRecorder, eval_freq: int):
        super().__init__()
        self.recorder, self.eval_freq = recorder, int(eval_freq)
        self._next = (recorder.model.num_timesteps // self.eval_freq + 1) * self.eval_freq

    def _on_step(self) -> bool:
        self.recorder.samples += sum(info.get("held_steps", 1) for info in self.locals["infos"])
        if self.num_timesteps >= self._next:
            self._next += self.eval_freq
            costs = self.recorder.evaluate_and_checkpoint()
            self.logger.record("eval/mean_cost", float(costs.mean()))
        return True
