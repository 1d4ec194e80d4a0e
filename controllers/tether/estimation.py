"""The rigid-rod tether as a filter model, for the measurement-observation environments.

``tether_filter_factory(env)`` returns ``make_filter()`` for
:class:`~controllers.in_the_loop.FilterInTheLoop`: the filter's state is (theta, theta', Lambda,
Lambda'), its process model is eq. (28) integrated by RK4 over one control sample under the
tension of the action applied, and its measurement model reads each of the environment's sensors
(range and reel length see Lambda, the line of sight sees theta, the reel rate sees Lambda').
The measurement noise is the sensors' own; the process noise stands for what the rigid model
does not know (tether mass and elasticity on the flexible plant).
"""

from collections.abc import Callable

import numpy as np

from controllers.filters import SquareRootUKF
from tether_env.physics import rigid_tether

__all__ = ["SENSOR_STATE_INDEX", "tether_filter_factory"]

#: Which state component each tether sensor reads.
SENSOR_STATE_INDEX = {"range": 2, "line_of_sight": 0, "reel_length": 2, "reel_rate": 3}
#: Process noise per sample (standard deviations of theta, theta', Lambda, Lambda'): about the
#: per-sample model error of the rigid rod on the default flexible tether.
DEFAULT_PROCESS_STD = (1e-5, 1e-4, 1e-5, 1e-4)


def tether_filter_factory(
    env,
    filter_class=SquareRootUKF,
    *,
    process_std=DEFAULT_PROCESS_STD,
    initial_std=(1e-3, 1e-3, 1e-3, 1e-3),
    substeps: int = 2,
    **filter_kwargs,
) -> Callable:
    """``make_filter()`` for a tether environment built with ``observation="measurement"``.

    Parameters
    ----------
    env : gymnasium.Env
        The (wrapped) tether environment; its task supplies the sample, the action map, the
        nominal start state (and its spread ``initial_state_std``) and the sensor suite.
    filter_class : type
        SquareRootUKF (default), UnscentedKalmanFilter or ExtendedKalmanFilter.
    process_std, initial_std : sequence of 4 floats
        Process noise per sample, and the initial standard deviation where the environment
        draws no initial perturbation.
    substeps : int
        RK4 steps per sample in the process model.
    """
    task = env.unwrapped
    sensors = task.sensor_suite.sensors
    unknown = [s.name for s in sensors if s.name not in SENSOR_STATE_INDEX]
    if unknown:
        raise ValueError(f"no measurement model for sensors {unknown}")
    read = np.array([SENSOR_STATE_INDEX[s.name] for s in sensors])
    noise = np.concatenate(
        [np.broadcast_to(np.asarray(s.noise_std, float), (s.size,)) for s in sensors]
    )
    bias = np.concatenate([np.broadcast_to(np.asarray(s.bias, float), (s.size,)) for s in sensors])
    dt = task.control_dt
    spread = task.initial_state_std if task.initial_state_std is not None else initial_std
    x0 = np.array(task.initial_state, dtype=float)
    P0 = np.diag(np.maximum(np.asarray(spread, float), 1e-12) ** 2)
    Q = np.diag(np.asarray(process_std, float) ** 2)
    R = np.diag(np.maximum(noise, 1e-12) ** 2)

    def fx(X, action):
        X = np.asarray(X)
        tension = task.action_to_tension(np.clip(np.asarray(action).reshape(-1)[0], -1.0, 1.0))
        columns = tuple(X[..., i] for i in range(4))
        trig = (np.sin, np.cos)
        (th, w, lam, lr), _ = rigid_tether.rk4_sample(columns, tension, dt, substeps, None, *trig)
        return np.stack([th, w, lam, lr], axis=-1)

    def hx(X):
        return np.asarray(X)[..., read] + bias

    def make_filter():
        return filter_class(fx, hx, Q, R, x0, P0, **filter_kwargs)

    return make_filter
