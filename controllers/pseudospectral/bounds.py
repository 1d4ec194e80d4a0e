"""Control bounds in the solver: the active sets of the semismooth Newton iteration and the
continuation that tightens the bounds in stages from a cold guess (docs/optimal_control.md,
"Control bounds")."""

import math

import numpy as np

__all__ = ["MAX_ACTIVE_SET_RETURNS", "ActiveSets", "continuation_stages"]

# With control bounds: the number of returns of the active set to a set it had before (not
# the one of the previous iteration) after which the iteration stops as cycling (status 7).
MAX_ACTIVE_SET_RETURNS = 8

# The continuation's stages: the bounds widened by these fractions of the amount by which the
# unbounded solution exceeds them, then the bounds themselves.
_CONTINUATION = (0.5, 0.25)


def continuation_stages(u: np.ndarray, bounds: tuple) -> list:
    """The bounds of the continuation's stages from the unbounded solution's controls ``u``."""
    low, high = bounds
    below = np.minimum(u.min(axis=0) - low, 0.0)
    above = np.maximum(u.max(axis=0) - high, 0.0)
    stages = [(low + fraction * below, high + fraction * above) for fraction in _CONTINUATION]
    if not (below.any() or above.any()):
        stages = []  # the bounds do not bind the unbounded solution
    return [*stages, bounds]


class ActiveSets:
    """The active sets of a bounded solve: whether each iteration changed it, how often it
    returned to a set it had before, and the smallest step since it last changed (the
    divergence test compares with that: a change of the active set restarts the Newton
    iteration's convergence)."""

    def __init__(self):
        self.previous = None
        self.seen: set[bytes] = set()
        self.returns = 0
        self.smallest_step = math.inf

    def record(self, active: np.ndarray, step: float) -> bool:
        """Record one iteration's active set and step; whether the set changed."""
        key = active.tobytes()
        changed = key != self.previous
        if changed:
            if key in self.seen:
                self.returns += 1
            self.seen.add(key)
            self.previous = key
            self.smallest_step = step
        else:
            self.smallest_step = min(self.smallest_step, step)
        return changed
