"""Receding-horizon controllers for two of Gymnasium's classic-control tasks,
``MountainCarContinuous-v0`` and ``Pendulum-v1``, built from the public API only:
:class:`~controllers.pseudospectral.OptimalControlProblem` with ``control_bounds``,
:class:`~controllers.rhc.RecedingHorizonPolicy` with ``state_from_obs`` and ``initial_guess``.
``scripts/classic_control.py`` scores them as rl-baselines3-zoo scores its agents.
"""

from controllers.classic_control.mountain_car import (
    MOUNTAIN_CAR_SLOPE,
    MountainCarModel,
    mountain_car_rhc,
    pumping_guess,
)
from controllers.classic_control.pendulum import PendulumModel, pendulum_rhc, swing_up_guess

__all__ = [
    "BUILDERS",
    "MOUNTAIN_CAR_SLOPE",
    "MountainCarModel",
    "PendulumModel",
    "mountain_car_rhc",
    "pendulum_rhc",
    "pumping_guess",
    "swing_up_guess",
]

BUILDERS = {"MountainCarContinuous-v0": mountain_car_rhc, "Pendulum-v1": pendulum_rhc}
"""The receding-horizon policy of each supported task id."""
