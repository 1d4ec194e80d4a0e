"""The F-15 with a stabilator fault as a benchmark family."""

import math
from collections.abc import Callable

import gymnasium as gym
import numpy as np

from agents.benchmark.registry import EnvFamily, register_env_family
from agents.benchmark.spec import FILTER_KINDS
from controllers.evaluation import Episode
from controllers.f15 import episode_metrics, fault_onset
from tether_env.scenarios import F15_FAULTS, F15_ID, Scenario, scenario

F15_METRICS = {
    "loss_of_control": "loss of control",
    "recovery_s": "recovery [s]",
    "cost_pre_fault": "cost/step pre-fault",
    "cost_post_fault": "cost/step post-fault",
    "effort": "effort",
}


def _f15_scenarios(env_id: str) -> dict[str, Scenario]:
    """The control scenarios, one per fault of :data:`~tether_env.scenarios.F15_FAULTS`."""
    return {name: scenario(env_id, name) for name in F15_FAULTS}


def _f15_env(env_id: str, env_kwargs: dict, filtered: bool) -> gym.Env:
    """The sensor environment behind the filter, else the true state and fault in the
    filter's 20-component layout (what the controllers and the RL agents act on)."""
    from controllers.f15 import PrivilegedObservation

    env = gym.make(env_id, **env_kwargs)
    return env if filtered else PrivilegedObservation(env)


def _f15_metrics(env, episode: Episode) -> dict:
    """:func:`controllers.f15.episode_metrics` as a record (NaN for a missing figure);
    success: no loss of control and recovered by the end."""
    onset = fault_onset(episode)
    figures = episode_metrics(episode, env, onset)
    record = {
        "success": not figures["lost"] and figures["recovery_s"] is not None,
        "loss_of_control": figures["lost"],
        "fault_onset_s": onset,
    }
    for key in ("recovery_s", "cost_pre_fault", "cost_post_fault", "effort"):
        record[key] = math.nan if figures[key] is None else figures[key]
    return record


def _f15_trajectory(episode: Episode) -> dict:
    return {
        "time": episode.info_array("time"),
        "state": episode.info_array("state"),
        "command": episode.info_array("command"),
    }


def _f15_overlay(trajectory: dict) -> tuple[str, dict]:
    """Roll and pitch, and the altitude error from the command, against seconds."""
    from tether_env.physics.f15 import euler_from_quaternion

    t, state = trajectory["time"], trajectory["state"]
    roll, pitch, _ = euler_from_quaternion(state[:, 6:10])
    return "time [s]", {
        "roll [deg]": (t, np.degrees(roll)),
        "pitch [deg]": (t, np.degrees(pitch)),
        "altitude error [ft]": (t, state[:, 2] - trajectory["command"][:, 2]),
    }


def _f15_filter(env) -> Callable:
    """The square-root UKF of the environment's sensors (:func:`controllers.f15.
    srukf_factory`), the action as its input."""
    from controllers.f15 import srukf_factory

    return srukf_factory(env)


def _f15_model(env):
    from controllers.f15 import LinearF15Model

    return LinearF15Model(env.unwrapped.plant, env.unwrapped.trim)


def _rhc_for_f15(env, **options):
    """``FaultAdaptiveRHC`` (``options``: its horizon, degree, ...), as in
    ``scripts/f15_control.py``."""
    from controllers.f15 import FaultAdaptiveRHC

    return FaultAdaptiveRHC(_f15_model(env), control_dt=env.unwrapped.dt, **options)


def _baseline_for_f15(env):
    """The fault-unaware ``TrimLQRPolicy`` of the nominal model (it has no options)."""
    from controllers.f15 import TrimLQRPolicy

    return TrimLQRPolicy(_f15_model(env))


register_env_family(
    F15_ID,
    EnvFamily(
        scenarios=_f15_scenarios,
        make_env=_f15_env,
        builders={"rhc": _rhc_for_f15, "baseline": _baseline_for_f15},
        make_filter=_f15_filter,
        episode_metrics=_f15_metrics,
        task_metrics=F15_METRICS,
        control_period_s=lambda env: env.unwrapped.dt,
        trajectory=_f15_trajectory,
        overlay=_f15_overlay,
        # The baseline is the script's "lqr": the fault-unaware LQR fed by the SR-UKF.
        filter_kinds=(*FILTER_KINDS, "baseline"),
    ),
)
