"""How an episode of the project's environments ends, the same for every plant.

Each task has a fixed end (``episode_time``) at which its objective charges a terminal cost: the
end of the task is a terminal state, so the step that reaches it returns ``terminated=True``
with ``info["termination_reason"] == EPISODE_END``, and nothing is bootstrapped from it. Losing
the plant (the tether, the aircraft) terminates too, with the failure as the reason. The
environments never truncate; a time limit put around them (e.g. ``gymnasium.wrappers.TimeLimit``
shorter than the task) does, and a learner bootstraps from that cut as it should.
"""

from collections.abc import Mapping

__all__ = ["EPISODE_END", "ended_in_loss"]

EPISODE_END = "episode_end"
"""``info["termination_reason"]`` of an episode that ran to ``episode_time``: not a failure."""


def ended_in_loss(info: Mapping) -> bool:
    """Whether the step whose ``info`` this is lost the plant (a failure termination)."""
    return info.get("termination_reason") not in (None, EPISODE_END)
