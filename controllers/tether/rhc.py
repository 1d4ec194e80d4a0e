"""The receding-horizon retrieval controller of a tether environment."""

from controllers.rhc import RecedingHorizonPolicy
from controllers.tether.problems import task_problem

__all__ = ["tether_rhc"]


def tether_rhc(
    env, *, horizon: float = 2.0, tension_bounds: bool = True, **options
) -> RecedingHorizonPolicy:
    """The paper's retrieval controller for a tether environment ``env``: its objective (Q, R,
    S_f, x_f, u_d), sample and action map, the rigid-rod prior model, horizon T = 2.

    ``tension_bounds`` (default True) plans within the reel's tensions 0 <= u <= u_max (see
    :func:`~controllers.tether.problems.task_problem`); False is the paper's unbounded plan,
    which the environment clips. On the paper's retrieval the applied tension stays inside the
    bounds, but about 7 % of the unbounded plans ask for negative tension late in their horizon;
    the bounded plans differ there, and J by a few parts in a million.

    ``options`` go to :class:`~controllers.rhc.RecedingHorizonPolicy` (solver options such as
    ``degree``, ``method``, ``alpha``...)."""
    task = env.unwrapped
    return RecedingHorizonPolicy(
        task_problem(task, horizon, tension_bounds=tension_bounds),
        control_dt=task.control_dt,
        to_action=task.tension_to_action,
        **options,
    )
