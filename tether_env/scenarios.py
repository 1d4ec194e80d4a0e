"""Named scenarios: the starts and faults that the benchmark, the scripts and the RL configs use.

A :class:`Scenario` is a name and the keyword arguments it adds to an environment's constructor.
This module is the one place where they are defined; everything else refers to them by name
(``scenario(env_id, "perturbed")``, ``scenario: hard_over`` in an RL config).

Tether retrieval (both plants):

- ``nominal``: the paper's start (0, 0, 1, 0), no randomness;
- ``perturbed``: the start drawn around it with standard deviations :data:`TETHER_START_STD`
  (also the RL agents' training distribution).

F-15 (``tether_env/F15Fault-v0``), full sensors, :data:`F15_EPISODE_TIME_S` s, the fault's onset
drawn uniformly in :data:`F15_ONSET_S` s:

- ``locked``: the left stabilator freezes where it is;
- ``hard_over``: the left stabilator runs to +5°;
- ``loss_of_effectiveness``: the left stabilator keeps 5 % of its effectiveness;
- ``any_fault``: one of these three per episode, drawn uniformly (a training distribution: the
  benchmark scores each fault on its own).

F-15 estimation scenarios (``scripts/estimation.py``, 20 s flights with the onset in
:data:`ESTIMATION_ONSET_S`, so that every flight has 10 s or more after the fault):
``estimation_A`` (full sensors, the lock), ``estimation_B`` (degraded sensors, the hard-over).
"""

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "ESTIMATION_ONSET_S",
    "ESTIMATION_SCENARIOS",
    "ESTIMATION_TIME_S",
    "F15_EPISODE_TIME_S",
    "F15_FAULTS",
    "F15_ONSET_S",
    "TETHER_START_STD",
    "Scenario",
    "f15_scenario",
    "scenario",
    "scenarios",
]

RIGID_ID = "tether_env/RigidTetherRetrieval-v0"
FLEXIBLE_ID = "tether_env/FlexibleTetherRetrieval-v0"
F15_ID = "tether_env/F15Fault-v0"


TETHER_START_STD = (0.1, 0.05, 0.05, 0.02)
"""Standard deviations of the perturbed start (θ, θ', Λ, Λ'), nondimensional."""

F15_FAULTS = {
    "locked": {"kind": "locked", "target": "stabilator_left"},
    "hard_over": {"kind": "hard_over", "target": "stabilator_left", "value": 5.0 * (np.pi / 180.0)},
    "loss_of_effectiveness": {
        "kind": "loss_of_effectiveness",
        "target": "stabilator_left",
        "value": 0.05,
    },
}
"""The left stabilator's faults by name (onset set by the scenario): it locks where it is, goes
hard over to +5 deg, or keeps 5 % of its effectiveness (k = 0.05: nearly a lock, but still
moving with the command, so the offset b stays 0 and only k tells the fault)."""
F15_ONSET_S = (8.0, 12.0)
"""Range of the fault's onset (s) in the control scenarios, drawn uniformly per episode."""
F15_EPISODE_TIME_S = 30.0
ESTIMATION_ONSET_S = (6.0, 10.0)
"""Range of the fault's onset (s) in the estimation scenarios."""
ESTIMATION_TIME_S = 20.0
ESTIMATION_SCENARIOS = {
    "estimation_A": ("locked", "full"),
    "estimation_B": ("hard_over", "degraded"),
}
"""The estimation scenarios' (fault, sensor suite) by name."""


@dataclass
class Scenario:
    """Keyword arguments of an environment's constructor under a name.

    ``deterministic`` marks scenarios in which every seed gives the same episode (no random
    start, no noise): an evaluation of a deterministic policy needs only one seed.
    """

    name: str
    env_kwargs: dict = field(default_factory=dict)
    deterministic: bool = False


def f15_scenario(
    fault: str,
    episode_time: float = F15_EPISODE_TIME_S,
    onset: float | Sequence[float] = F15_ONSET_S,
    sensors: str = "full",
    name: str | None = None,
) -> Scenario:
    """The left stabilator's ``fault`` (a key of :data:`F15_FAULTS`) at an onset drawn uniformly
    in ``onset`` s (a number: that time), ``episode_time`` s, the ``sensors`` suite."""
    if fault not in F15_FAULTS:
        raise ValueError(f"fault must be one of {sorted(F15_FAULTS)}, got {fault!r}")
    onset = [float(onset)] * 2 if np.isscalar(onset) else [float(v) for v in onset]
    faults = [{**F15_FAULTS[fault], "onset": onset}]
    return Scenario(
        name or fault, {"faults": faults, "episode_time": float(episode_time), "sensors": sensors}
    )


def _any_f15_fault() -> Scenario:
    """One of :data:`F15_FAULTS` per episode, each as in its own scenario."""
    each = [f15_scenario(fault).env_kwargs for fault in F15_FAULTS]
    shared = {key: value for key, value in each[0].items() if key != "faults"}
    return Scenario("any_fault", {**shared, "fault_choices": [kw["faults"] for kw in each]})


def _tether() -> dict[str, Scenario]:
    return {
        "nominal": Scenario("nominal", {}, deterministic=True),
        "perturbed": Scenario("perturbed", {"initial_state_std": list(TETHER_START_STD)}),
    }


def _f15() -> dict[str, Scenario]:
    named = {fault: f15_scenario(fault) for fault in F15_FAULTS}
    named["any_fault"] = _any_f15_fault()
    for name, (fault, sensors) in ESTIMATION_SCENARIOS.items():
        named[name] = f15_scenario(fault, ESTIMATION_TIME_S, ESTIMATION_ONSET_S, sensors, name)
    return named


_SCENARIOS = {RIGID_ID: _tether, FLEXIBLE_ID: _tether, F15_ID: _f15}


def scenarios(env_id: str) -> dict[str, Scenario]:
    """The named scenarios of ``env_id`` (fresh objects: callers may change them)."""
    if env_id not in _SCENARIOS:
        raise ValueError(f"no scenarios for {env_id!r}; known: {sorted(_SCENARIOS)}")
    return _SCENARIOS[env_id]()


def scenario(env_id: str, name: str) -> Scenario:
    """The scenario ``name`` of ``env_id``."""
    named = scenarios(env_id)
    if name not in named:
        raise ValueError(f"{env_id} has no scenario {name!r}; known: {sorted(named)}")
    return named[name]
