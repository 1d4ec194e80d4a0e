"""The receding-horizon retrieval controller of a tether environment."""

from controllers.rhc import RecedingHorizonPolicy
from controllers.tether.problems import task_problem

__all__ = ["tether_rhc"]


def tether_rhc(env, *, horizon: float = 2.0, **options) -> RecedingHorizonPolicy:
    """The paper's retrieval controller for a tether environment ``env``: its objective (Q, R,
    S_f, x_f, u_d), sample and action map, the rigid-rod prior model, horizon T = 2.

    ``options`` go to :class:`~controllers.rhc.RecedingHorizonPolicy` (solver options such as
    ``degree``, ``method``, ``alpha``...)."""
    task = env.unwrapped
    return RecedingHorizonPolicy(
        task_problem(task, horizon),
        control_dt=task.control_dt,
        to_action=task.tension_to_action,
        **options,
    )
