"""Globalisation of the solver's Newton iteration (docs/optimal_control.md, "Globalisation"):
the sufficient-decrease test of its backtracking line search, the rule that shortens the step,
and the shift that makes an indefinite control Hessian positive definite.

The line search's merit is the natural level function T(z) = |J(z)^-1 F(z)|^2 of the
collocated optimality conditions F = 0 (Deuflhard): the squared norm of Newton's own step,
measured on the nodal states as the convergence test is. Along Newton's direction its slope at
0 is -2 T, as that of the residual's sum of squares is; unlike the sum of squares it does not
depend on how the rows of F are scaled (affine invariance), and it accepts the full steps of a
Newton iteration that converges (the raw sum of squares rises 7000-fold on the first full step
of Table 1's problem, which converges in 8). Its value at a trial point is the next iteration's
step, so a full step that passes costs nothing extra.
"""

import math

import numpy as np

__all__ = [
    "ARMIJO_FRACTION",
    "MIN_STEP_LENGTH",
    "ControlDamping",
    "collocation_residual",
    "hessian_shift",
    "shorter_step",
    "sufficient_decrease",
]

#: Sufficient decrease: a step of length alpha is accepted when the merit falls to at most
#: (1 - 2 ARMIJO_FRACTION alpha) times its value (Armijo's rule for a slope of -2 merit).
ARMIJO_FRACTION = 1e-4
#: A line search that would need a step length below this has failed (status 8).
MIN_STEP_LENGTH = 1e-4
#: The control damping's first value, as a fraction of max(1, largest |R_ij|), and the largest
#: multiple of that it may reach (a line search that fails beyond it reports status 8).
DAMPING_START = 1e-2
DAMPING_MAX = 1e6
#: A shifted control Hessian's smallest eigenvalue is at least this fraction of the largest
#: eigenvalue magnitude over the nodes (and of 1).
_SHIFT_FLOOR = 1e-3


def collocation_residual(diff, x0, x, u, lam, f, a, b, r_x, r_u, terminal_residual, projection):
    """The sum of squares of the collocated optimality conditions at (x, u, lam).

    ``diff`` is the scaled differentiation matrix, f, a, b the dynamics and Jacobians at the
    iterate, (r_x, r_u) the running cost's total gradient, ``terminal_residual`` (n,) that of
    the terminal condition; ``projection`` None without control bounds, else (low, high, g)
    with g (K, m) > 0 the scaling of the projected stationarity residual. Non-finite values
    give inf.
    """
    state = diff @ x - f
    state[0] = x[0] - x0
    costate = diff @ lam + r_x + np.matmul(lam[:, None, :], a)[:, 0, :]
    costate[-1] = terminal_residual
    stationarity = r_u + np.matmul(lam[:, None, :], b)[:, 0, :]
    if projection is not None:
        low, high, g = projection
        stationarity = u - np.clip(u - stationarity / g, low, high)
    total = float(
        np.vdot(state, state) + np.vdot(costate, costate) + np.vdot(stationarity, stationarity)
    )
    return total if math.isfinite(total) else math.inf


def sufficient_decrease(alpha: float, merit: float, trial_merit: float) -> bool:
    """Armijo's test for a step of length ``alpha`` (False for a non-finite trial merit)."""
    return trial_merit <= (1.0 - 2.0 * ARMIJO_FRACTION * alpha) * merit


def shorter_step(alpha: float, merit: float, trial_merit: float) -> float:
    """The next step length after ``alpha`` failed: the minimiser of the quadratic through the
    merit, its slope -2 merit at 0 and the trial merit at alpha, kept within [alpha / 10,
    alpha / 2] (alpha / 10 for a non-finite trial)."""
    if not math.isfinite(trial_merit):
        return 0.1 * alpha
    curvature = trial_merit - merit + 2.0 * merit * alpha
    minimiser = merit * alpha * alpha / curvature if curvature > 0.0 else 0.5 * alpha
    return min(max(minimiser, 0.1 * alpha), 0.5 * alpha)


def hessian_shift(g_uu: np.ndarray) -> np.ndarray:
    """Per node the multiple mu of the identity that makes G_uu + mu I positive definite
    (0 where it is; (K,)).

    Where the smallest eigenvalue e_min is below the floor (a fraction of the largest
    eigenvalue magnitude), the shift moves it to max(|e_min|, floor): a negative curvature is
    replaced by its mirror image, the step Levenberg-Marquardt-like. The fixed point H_u = 0 is
    the same with any shift; only the step to it changes.
    """
    eigenvalues = np.linalg.eigvalsh(g_uu)
    lowest = eigenvalues[:, 0]
    floor = _SHIFT_FLOOR * max(1.0, float(np.abs(eigenvalues).max()))
    if not math.isfinite(floor):
        return np.full(len(g_uu), np.nan)
    return np.where(lowest < floor, np.maximum(np.abs(lowest), floor) - lowest, 0.0)


class ControlDamping:
    """Levenberg-Marquardt damping of the control step: mu I added to every node's G_uu.

    mu starts at 0 (Newton's step unchanged, so a solve whose full steps pass is not affected),
    grows tenfold (from DAMPING_START max(1, |R|)) after a step the line search had to shorten
    and when a line search fails (the iteration then restarts from its last accepted iterate),
    and shrinks tenfold to 0 after full steps. Damping shortens the control's step where the
    dynamics hardly depend on it (a saturated actuator) and the step of u would be huge; like
    the shift it leaves the fixed point H_u = 0 unchanged.
    """

    def __init__(self, control_weight):
        self.unit = DAMPING_START * max(1.0, float(np.abs(control_weight).max(initial=0.0)))
        self.value = 0.0

    def increase(self) -> bool:
        """Grow mu; False when it is already at its largest."""
        if self.value >= DAMPING_MAX * self.unit:
            return False
        self.value = max(10.0 * self.value, self.unit)
        return True

    def adapt(self, length: float):
        """After an accepted step of ``length``: grow mu when it was shortened, shrink it after
        a full one."""
        if length < 1.0:
            self.increase()
        elif self.value:
            self.value = 0.1 * self.value if self.value > self.unit else 0.0
