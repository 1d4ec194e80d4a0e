"""The F-15 linearised at trim: the prior model of the fault-adaptive controllers.

:class:`LinearF15Model` is the aircraft linearised at trim in a reduced state of 11 deviations
(altitude, u, v, w, roll, pitch, p, q, r and the two engines' power: the filter state without
heading, which nothing depends on on a flat Earth, and without the actuator states) and 4
controls (symmetric stabilator, aileron, rudder, throttle: the environment's action). The
actuators (0.05 s lag) are taken as quasi-static, the effective deflection k u + b: their
-20 /s modes are not resolved by a low-degree polynomial over the horizon (the solver rejects
such plans as unresolved), and they are fast beside the 2-4 rad/s short period. The fault
parameters enter exactly through the effective deflection: they scale the stabilator column of
B and add a constant term.

:func:`linearise` gives the Jacobians of the full plant model (19 states, 5 controls).
"""

import numpy as np
import scipy.linalg

from controllers.f15.estimation import N_FILTER_STATE, to_filter_state, to_plant_state
from controllers.numdiff import jacobian
from tether_env.envs.f15_fault import (
    ACTION_WEIGHT,
    TRACKING_ERROR_SCALE,
    TRACKING_ERROR_WEIGHT,
    command_to_action,
)
from tether_env.physics.f15 import N_CONTROL, N_PARAMETER, N_STATE, F15Plant

__all__ = ["N_REDUCED", "REDUCED", "LinearF15Model", "euler_state_derivative", "linearise"]

# Filter-state indices kept in the reduced model (no heading, no actuator states).
REDUCED = np.array([0, 1, 2, 3, 4, 5, 7, 8, 9, 10, 11])
N_REDUCED = REDUCED.size
SURFACE_STATES = slice(12, 16)  # filter-state indices of the effective deflections
# Plant control (5) from the environment's 4 controls: the stabilator drives both halves.
CONTROL_MAP = np.array(
    [[1, 0, 0, 0], [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float
)


def euler_state_derivative(plant: F15Plant, xf, u, p=None):
    """Time derivative of filter states (K, 16) (Euler coordinates), complex-step safe."""
    xf = np.atleast_2d(xf)
    xdot = plant.f(to_plant_state(xf), u, p)
    roll, pitch = xf[:, 4], xf[:, 5]
    pp, qq, rr = xf[:, 7], xf[:, 8], xf[:, 9]
    turn = qq * np.sin(roll) + rr * np.cos(roll)
    euler_rates = [pp + turn * np.tan(pitch), qq * np.cos(roll) - rr * np.sin(roll),
                   turn / np.cos(pitch)]  # fmt: skip
    return np.column_stack([xdot[:, 2], xdot[:, 3:6], *euler_rates, xdot[:, 10:19]])


class LinearF15Model:
    """The F-15 linearised at trim, reduced to 11 states, with the stabilator fault exact.

    Parameters
    ----------
    plant : F15Plant
    trim : TrimResult

    Attributes
    ----------
    A, B : ndarray (11, 11), (11, 4)
        Nominal Jacobians in deviation coordinates (states from trim, controls from trim),
        the surfaces at their effective deflection.
    Q, R : ndarray
        Running weights equal to the environment's cost, linearised: Q = 2 Cᵀ W C on the
        tracked outputs (roll, pitch, altitude, airspeed, sideslip, p, q, r) plus 1e-6 on every
        state (detectability), R = 2 (w_a + extra) Dᵀ D (w_a = 0.01 of the environment per
        squared action, D the action per unit control): the environment's own weight gives
        gains (80° of stabilator per degree of pitch) that the quasi-static model cannot
        honour with real actuators, so ``action_weight`` adds to it.

    Parameters
    ----------
    plant : F15Plant
    trim : TrimResult
    action_weight : float
        The extra weight per squared action.
    """

    def __init__(self, plant: F15Plant, trim, action_weight: float = 30.0):
        self.plant, self.trim = plant, trim
        self.x_trim = to_filter_state(trim.x)[0]
        self.u_trim = trim.u.copy()
        self.control_trim = trim.u[[0, 2, 3, 4]]
        point = np.concatenate([self.x_trim, self.u_trim])[None]
        jac = jacobian(lambda z: euler_state_derivative(plant, z[:, :16], z[:, 16:]), point)[0]
        self.A = jac[np.ix_(REDUCED, REDUCED)]
        # d(flight state)/d(effective deflection) of each surface: left, right, aileron, rudder.
        self.surface_columns = jac[REDUCED, SURFACE_STATES]
        self.B = self.surface_columns @ CONTROL_MAP[:4] + jac[REDUCED][:, 16:] @ CONTROL_MAP
        speed = np.linalg.norm(self.x_trim[1:4])
        outputs = np.zeros((8, N_REDUCED))
        outputs[0, 4] = outputs[1, 5] = outputs[2, 0] = 1.0
        outputs[3, 1:4] = self.x_trim[1:4] / speed
        outputs[4, 2] = 1.0 / speed
        outputs[5:8, 6:9] = np.eye(3)
        weight = np.diag(TRACKING_ERROR_WEIGHT / TRACKING_ERROR_SCALE**2)
        self.Q = 2.0 * outputs.T @ weight @ outputs + 1e-6 * np.eye(N_REDUCED)
        per_unit = 1.0 / np.abs(command_to_action(np.ones(5), plant) - command_to_action(
            np.zeros(5), plant))  # fmt: skip
        action_scale = np.diag(np.concatenate([per_unit[:3], [2.0]]))
        self.R = 2.0 * (ACTION_WEIGHT + action_weight) * action_scale.T @ action_scale
        self.lqr_gain = self.gain(self.A, self.B)[0]
        # Range of each control deviation (stabilator, aileron, rudder, throttle) from trim.
        lows = np.array([plant.surface_min[0], plant.surface_min[2], plant.surface_min[3], 0.0])
        highs = np.array([plant.surface_max[0], plant.surface_max[2], plant.surface_max[3], 1.0])
        self.control_low = lows - self.control_trim
        self.control_high = highs - self.control_trim

    def split(self, estimate):
        """Reduced deviation state (11,), stabilator gains k (2,) and offsets b (2,)."""
        estimate = np.asarray(estimate, dtype=float)
        deviation = estimate[:N_FILTER_STATE] - self.x_trim
        theta = estimate[N_FILTER_STATE:]
        return deviation[REDUCED], theta[:2], theta[2:]

    def faulty(self, gain, offset):
        """(B, c): control matrix and constant term of the model whose stabilator halves deflect
        by ``gain * u + offset`` from trim for a stabilator command u from trim (deviation
        coordinates; c = 0 for gain 1, offset 0)."""
        stabilators = self.surface_columns[:, :2]
        B = self.B.copy()
        B[:, 0] = stabilators @ np.asarray(gain, dtype=float)
        return B, stabilators @ np.asarray(offset, dtype=float)

    def effective_fault(self, k, b, command):
        """Gain and offset for :meth:`faulty` from estimated k, b and the stabilator command.

        Without excitation the data fix the deflection k u + b at the commands flown, not k and
        b apart, and a filter's k̂ can wander far outside [0, 1] (to -8 after a hard-over).
        The gain is therefore k̂ clipped to [0, 1] (no fault modelled amplifies a surface) and
        the offset is chosen so that the model reproduces the estimated deflection
        k̂ u_c + b̂ at the current command u_c. For a true k in [0, 1] both are exact.
        """
        k, b = np.asarray(k, dtype=float), np.asarray(b, dtype=float)
        gain = np.clip(k, 0.0, 1.0)
        trim = self.u_trim[:2]
        return gain, k * command + b - trim - gain * (command - trim)

    def gain(self, A, B):
        """LQR gain K (u = −K x) and Riccati solution of (A, B) with the model's weights."""
        P = scipy.linalg.solve_continuous_are(A, B, self.Q, self.R)
        P = 0.5 * (P + P.T)
        return np.linalg.solve(self.R, B.T @ P), P

    def steady_state(self, B, c, travel: float = 0.98, sideslip_weight: float = 100.0):
        """The state and control deviations (11,), (4,) that hold the model still
        (A x + B u + c = 0) at least running cost, with every control inside ``travel`` of its
        range (an active set: controls beyond it are fixed at it and the rest re-solved).

        Sideslip costs ``sideslip_weight`` times its running weight here: the drag table is
        V-shaped in |β|, so the linearisation at β = 0 (the mean of both slopes) sees no drag
        from it, and a trim that leans on sideslip bleeds energy the model does not know of.
        """
        n, m = N_REDUCED, 4
        low, high = self.control_low * travel, self.control_high * travel
        fixed = np.zeros(m, dtype=bool)
        value = np.zeros(m)
        for _ in range(m + 1):
            rows = np.flatnonzero(fixed)
            size = 2 * n + m + rows.size
            kkt = np.zeros((size, size))
            kkt[:n, :n], kkt[n : n + m, n : n + m] = self.Q, self.R
            kkt[2, 2] *= sideslip_weight
            kkt[n + m : 2 * n + m, :n], kkt[n + m : 2 * n + m, n : n + m] = self.A, B
            kkt[:n, n + m : 2 * n + m], kkt[n : n + m, n + m : 2 * n + m] = self.A.T, B.T
            for i, j in enumerate(rows):
                kkt[2 * n + m + i, n + j] = kkt[n + j, 2 * n + m + i] = 1.0
            rhs = np.concatenate([np.zeros(n + m), -c, value[rows]])
            solution = np.linalg.solve(kkt, rhs)
            x, u = solution[:n], solution[n : n + m]
            beyond = (u < low - 1e-12) | (u > high + 1e-12)
            if not beyond.any():
                return x, u
            fixed |= beyond
            value = np.clip(u, low, high) * fixed + value * ~beyond
        return x, u

    def to_action(self, control_deviation):
        """Environment action (4,) from a control deviation (4,)."""
        command = self.u_trim + CONTROL_MAP @ np.asarray(control_deviation, dtype=float)
        return command_to_action(command, self.plant)


def linearise(plant: F15Plant, x, u, p=None, method: str = "auto"):
    """Jacobians A = df/dx (K, 19, 19) and B = df/du (K, 19, 5) of ``plant`` at each row (or at
    one point: (19, 19) and (19, 5)).

    ``method``: that of :func:`controllers.numdiff.jacobian` (complex step by default: the model
    is analytic away from the kinks of limits and tables).
    """
    x = np.asarray(x, dtype=float)
    single = x.ndim == 1
    x = np.atleast_2d(x)
    if x.shape[1] != N_STATE:
        raise ValueError(f"x must have {N_STATE} columns, got shape {x.shape}")
    u = np.broadcast_to(np.atleast_2d(np.asarray(u, dtype=float)), (x.shape[0], N_CONTROL))
    p = plant.nominal_parameters if p is None else p
    p = np.broadcast_to(np.atleast_2d(np.asarray(p, dtype=float)), (x.shape[0], N_PARAMETER))

    def fun(z):
        rows = z.shape[0] // x.shape[0]
        return plant.f(z[:, :N_STATE], z[:, N_STATE:], np.tile(p, (rows, 1)))

    jac = jacobian(fun, np.concatenate([x, u], axis=1), method=method)
    a, b = jac[:, :, :N_STATE], jac[:, :, N_STATE:]
    return (a[0], b[0]) if single else (a, b)
