"""Controllers and filter models of the tether retrieval (both plants).

- :mod:`~controllers.tether.problems`: Williams' optimal control problems on the rigid-rod
  model (Table 1's station-keeping, the receding-horizon retrieval) and the whole-episode oracle;
- :mod:`~controllers.tether.rhc`: :func:`tether_rhc`, the receding-horizon controller of a
  tether environment;
- :mod:`~controllers.tether.estimation`: the rigid rod as the filter model of the measured
  tether;
- :mod:`~controllers.tether.baseline`: a feedback-linearised retrieval law.
"""

from controllers.tether.baseline import FeedbackLinearisedRetrieval
from controllers.tether.estimation import tether_filter_factory
from controllers.tether.problems import (
    STATIONKEEPING_X0,
    retrieval_oracle,
    retrieval_problem,
    rigid_dynamics_casadi,
    stationkeeping_problem,
    task_problem,
)
from controllers.tether.rhc import tether_rhc

__all__ = [
    "STATIONKEEPING_X0",
    "FeedbackLinearisedRetrieval",
    "retrieval_oracle",
    "retrieval_problem",
    "rigid_dynamics_casadi",
    "stationkeeping_problem",
    "task_problem",
    "tether_filter_factory",
    "tether_rhc",
]
