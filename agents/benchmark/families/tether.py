"""The two tether environments as benchmark families."""

import math
from collections.abc import Callable

import gymnasium as gym
import numpy as np

from agents.benchmark.registry import EnvFamily, register_env_family
from controllers.evaluation import Episode
from controllers.tether import FeedbackLinearisedRetrieval, tether_rhc
from tether_env.envs.episode_end import ended_in_loss
from tether_env.scenarios import FLEXIBLE_ID, RIGID_ID, scenarios

SUCCESS_TOLERANCE = 0.01
"""Success on the tether: the episode runs to its end (the tether not lost) and the final Lambda is
within this of Lambda_f (0.01, i.e. 200 m at L = 20 km, around the 1 km target)."""
RETRIEVED_LENGTH = 0.1
"""Retrieval time: first time Lambda < 0.1 (2 km), in orbits."""


def _tether_metrics(env, episode: Episode) -> dict:
    task = env.unwrapped
    states = episode.info_array("state")
    times = episode.info_array("time")
    lam_final = float(task.x_target[2])
    length_error = abs(float(states[-1, 2]) - lam_final)
    below = np.flatnonzero(states[:, 2] < RETRIEVED_LENGTH)
    return {
        "success": not ended_in_loss(episode.infos[-1]) and length_error <= SUCCESS_TOLERANCE,
        "final_length_error": length_error,
        "final_length_error_m": length_error * task.parameters.length,
        "retrieval_time_orbits": (
            float(times[below[0]] / (2.0 * math.pi)) if below.size else math.nan
        ),
        "max_abs_theta_deg": float(np.degrees(np.nanmax(np.abs(states[:, 0])))),
    }


TETHER_METRICS = {
    "final_length_error": "final dΛ",
    "retrieval_time_orbits": "t(Λ<0.1) [orbits]",
    "max_abs_theta_deg": "peak θ [deg]",
}


def _tether_env(env_id: str, env_kwargs: dict, filtered: bool) -> gym.Env:
    """The tether environment; ``observation="measurement"`` behind the filter."""
    if filtered:
        env_kwargs = {**env_kwargs, "observation": "measurement"}
    return gym.make(env_id, **env_kwargs)


def _tether_trajectory(episode: Episode) -> dict:
    return {
        "time": episode.info_array("time"),
        "state": episode.info_array("state"),
        "tension": np.array([i.get("tension", math.nan) for i in episode.infos]),
    }


def _tether_overlay(trajectory: dict) -> tuple[str, dict]:
    """Λ, θ and the applied tension against orbits."""
    orbits = trajectory["time"] / (2 * math.pi)
    state = trajectory["state"]
    return "orbits", {
        "Λ": (orbits, state[:, 2]),
        "θ [deg]": (orbits, np.degrees(state[:, 0])),
        "u": (orbits[1:], trajectory["tension"][1:]),
    }


def _tether_control_period_s(env) -> float:
    task = env.unwrapped
    return task.control_dt / task.parameters.orbit_rate


def _tether_filter(env) -> Callable:
    """The square-root UKF on the rigid model with the environment's sensors
    (:func:`controllers.tether.estimation.tether_filter_factory`, its default noise levels)."""
    from controllers.tether import tether_filter_factory

    return tether_filter_factory(env)


def _tether_oracle(env, episode: Episode) -> tuple[float, bool]:
    from controllers.tether import retrieval_oracle

    states = episode.info_array("state")
    result = retrieval_oracle(
        env.unwrapped,
        states[0],
        episode.info_array("time"),
        states,
        episode.info_array("tension")[1:],
    )
    return (float(result.cost) if result.success else math.nan), bool(result.success)


_TETHER_BUILDERS = {"rhc": tether_rhc, "baseline": FeedbackLinearisedRetrieval}
for _env_id, _oracle in ((RIGID_ID, _tether_oracle), (FLEXIBLE_ID, None)):
    register_env_family(
        _env_id,
        EnvFamily(
            scenarios=scenarios,
            make_env=_tether_env,
            builders=_TETHER_BUILDERS,
            make_filter=_tether_filter,
            episode_metrics=_tether_metrics,
            task_metrics=TETHER_METRICS,
            control_period_s=_tether_control_period_s,
            trajectory=_tether_trajectory,
            overlay=_tether_overlay,
            oracle=_oracle,
        ),
    )
