"""Figures of merit of one F-15 episode through a stabilator fault, and the faults scored.

Shared by ``scripts/f15_control.py`` and the F-15 family of the head-to-head benchmark
(:mod:`agents.benchmark`), so that both score an episode the same way:

- cost per step before and after the fault's onset (the environment's tracking cost, the crash
  cost of a loss of control left out: it is counted by ``lost``);
- ``lost``: the episode ended in a loss of control (envelope exceedance), not at its end;
- ``effort``: mean squared distance of the (clipped) action from the trim action per step;
- ``recovery_s``: time from the onset until the aircraft is back inside the band
  (:data:`RECOVERY_BAND`: roll, pitch and altitude errors) for good, i.e. from then to the end;
  0 if it never left the band, None if it is outside at the end or lost control.
"""

import numpy as np

from controllers.evaluation import Episode
from tether_env.envs.episode_end import ended_in_loss
from tether_env.physics.f15 import euler_from_quaternion

__all__ = [
    "RECOVERY_BAND",
    "episode_metrics",
    "fault_onset",
]

_DEG = np.pi / 180.0
RECOVERY_BAND = (2.0 * _DEG, 1.0 * _DEG, 50.0)
"""Recovered: |roll error| < 2°, |pitch error| < 1° and |altitude error| < 50 ft."""


def fault_onset(episode: Episode) -> float:
    """Onset (s) of the episode's first fault, as drawn at reset."""
    return float(episode.infos[0]["fault"]["faults"][0]["onset"])


def episode_metrics(episode: Episode, env, onset: float) -> dict:
    """Figures of one episode of ``env`` (an ``F15FaultEnv``, possibly wrapped) whose fault
    started at ``onset`` s (see the module docstring; None where a figure does not exist)."""
    env = env.unwrapped
    t = episode.info_array("time")[1:]
    cost = episode.info_array("step_cost")[1:]  # the tracking cost, without a crash's
    states = episode.info_array("state")[1:]
    command = episode.info_array("command")[1:]
    roll, pitch, _ = euler_from_quaternion(states[:, 6:10])
    roll_band, pitch_band, altitude_band = RECOVERY_BAND
    inside = (
        (np.abs(roll - command[:, 0]) < roll_band)
        & (np.abs(pitch - command[:, 1]) < pitch_band)
        & (np.abs(states[:, 2] - command[:, 2]) < altitude_band)
    )
    after = t >= onset
    outside_after = np.flatnonzero(after & ~inside)
    lost = ended_in_loss(episode.infos[-1])
    if lost:
        recovery = None
    elif outside_after.size == 0:
        recovery = 0.0
    elif outside_after[-1] == len(t) - 1:
        recovery = None
    else:
        recovery = float(t[outside_after[-1] + 1] - onset)
    actions = np.array(episode.actions, dtype=float)
    effort = np.sum((np.clip(actions, -1, 1) - env.action_trim) ** 2, axis=1)
    return {
        "cost_pre_fault": float(cost[~after].mean()) if np.any(~after) else None,
        "cost_post_fault": float(cost[after].mean()) if np.any(after) else None,
        "lost": lost,
        "effort": float(effort.mean()),
        "recovery_s": recovery,
    }
