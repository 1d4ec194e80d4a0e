"""Compiled (numba) kernel of the F-15 environment's per-step arithmetic: cost and envelope.

:func:`tether_env.envs.f15_fault._cost` and :func:`tether_env.envs.f15_fault._envelope_exceeded`
are the numpy reference; the kernel repeats their arithmetic operation for operation, sums
included (numpy adds a row of 8 terms as a pairwise tree, a row of 4 from left to right), so
its results are the reference's bit for bit, row by row, whatever the batch.
"""

import math

from numba import njit

__all__ = [
    "REASONS",
    "cost_and_envelope",
]

_JIT = {"cache": True, "error_model": "numpy"}  # IEEE results (inf, nan), no Python exceptions

REASONS = (
    "",
    "non-finite state",
    "bank beyond 75 deg",
    "pitch beyond 45 deg",
    "alpha outside [-10, 30] deg",
    "altitude loss beyond 2,000 ft",
)
"""Termination reason of each code the kernel returns (0: inside the envelope)."""


@njit(**_JIT)
def _finite(row):
    for value in row:
        if not math.isfinite(value):
            return False
    return True


@njit(**_JIT)
def cost_and_envelope(x, y, actions, commands, constants, step_cost, reason):
    """Per-row tracking cost and loss-of-control code (an index into :data:`REASONS`).

    Parameters
    ----------
    x : ndarray, shape (R, 19)
        Plant states.
    y : ndarray, shape (R, 13)
        Measurement truths.
    actions, commands : ndarray, shape (R, 4)
        Clipped normalised actions; roll, pitch, altitude and airspeed commands.
    constants : ndarray, shape (26,)
        Error scales (8), error weights (8), trim action (4), action weight, then the limits:
        bank, pitch, lowest alpha, highest alpha (rad) and the altitude floor (ft).
    step_cost : ndarray, shape (R,)
    reason : ndarray of int64, shape (R,)
        Outputs.
    """
    for r in range(x.shape[0]):
        c = commands[r]
        e0, e1 = y[r, 6] - c[0], y[r, 7] - c[1]
        e2, e3 = x[r, 2] - c[2], y[r, 0] - c[3]
        e4, e5, e6, e7 = y[r, 2], x[r, 10], x[r, 11], x[r, 12]
        q0, q1, q2, q3 = e0 / constants[0], e1 / constants[1], e2 / constants[2], e3 / constants[3]
        q4, q5, q6, q7 = e4 / constants[4], e5 / constants[5], e6 / constants[6], e7 / constants[7]
        t0, t1 = q0 * q0 * constants[8], q1 * q1 * constants[9]
        t2, t3 = q2 * q2 * constants[10], q3 * q3 * constants[11]
        t4, t5 = q4 * q4 * constants[12], q5 * q5 * constants[13]
        t6, t7 = q6 * q6 * constants[14], q7 * q7 * constants[15]
        tracking = ((t0 + t1) + (t2 + t3)) + ((t4 + t5) + (t6 + t7))
        d0, d1 = actions[r, 0] - constants[16], actions[r, 1] - constants[17]
        d2, d3 = actions[r, 2] - constants[18], actions[r, 3] - constants[19]
        effort = ((d0 * d0 + d1 * d1) + d2 * d2) + d3 * d3
        step_cost[r] = tracking + constants[20] * effort
        # The first failed check names the reason, in the reference's order.
        code = 0
        if x[r, 2] < constants[25]:
            code = 5
        if y[r, 1] < constants[23] or y[r, 1] > constants[24]:
            code = 4
        if abs(y[r, 7]) > constants[22]:
            code = 3
        if abs(y[r, 6]) > constants[21]:
            code = 2
        if not _finite(x[r]):
            code = 1
        reason[r] = code
