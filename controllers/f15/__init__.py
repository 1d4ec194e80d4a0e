"""Controllers, filter models and metrics of the F-15 with a stabilator fault.

- :mod:`~controllers.f15.estimation`: the filter models (Euler-coordinate state, fault
  parameters as random walks);
- :mod:`~controllers.f15.flights`: estimation flights and the filters' figures of merit;
- :mod:`~controllers.f15.linear`: the plant linearised at trim;
- :mod:`~controllers.f15.control`: the trim LQR, the fault-adaptive RHC, the privileged
  observation (the oracle's input) and the SR-UKF factory for the filter in the loop;
- :mod:`~controllers.f15.metrics`: the figures of merit of one controlled episode.
"""

from controllers.f15.control import (
    FaultAdaptiveRHC,
    PrivilegedObservation,
    TrimLQRPolicy,
    srukf_factory,
)
from controllers.f15.estimation import (
    ESTIMATED_PARAMETERS,
    FILTER_KINDS,
    FILTER_STATE_NAMES,
    N_AUGMENTED,
    N_FILTER_STATE,
    PARAMETER_INDEX,
    F15EstimationModel,
    to_filter_state,
    to_plant_state,
)
from controllers.f15.flights import (
    WINDOWS,
    ExcitationSAS,
    FilterRun,
    FlightRecord,
    Manoeuvre,
    detection_delay,
    fault_signature,
    fly,
    initial_estimate,
    run_filter,
    summarise_runs,
)
from controllers.f15.linear import (
    N_REDUCED,
    REDUCED,
    LinearF15Model,
    euler_state_derivative,
    linearise,
)
from controllers.f15.metrics import RECOVERY_BAND, episode_metrics, fault_onset

__all__ = [
    "ESTIMATED_PARAMETERS",
    "FILTER_KINDS",
    "FILTER_STATE_NAMES",
    "N_AUGMENTED",
    "N_FILTER_STATE",
    "N_REDUCED",
    "PARAMETER_INDEX",
    "REDUCED",
    "RECOVERY_BAND",
    "WINDOWS",
    "ExcitationSAS",
    "F15EstimationModel",
    "FaultAdaptiveRHC",
    "FilterRun",
    "FlightRecord",
    "LinearF15Model",
    "Manoeuvre",
    "PrivilegedObservation",
    "TrimLQRPolicy",
    "detection_delay",
    "episode_metrics",
    "euler_state_derivative",
    "fault_onset",
    "fault_signature",
    "fly",
    "initial_estimate",
    "linearise",
    "run_filter",
    "srukf_factory",
    "summarise_runs",
    "to_filter_state",
    "to_plant_state",
]
