"""The result of :func:`~controllers.pseudospectral.solver.solve_ocp`, in the manner of scipy's
``solve_bvp`` result, and the meaning of its status codes."""

from dataclasses import dataclass, field

import numpy as np

from controllers.pseudospectral.linear import ReusedLUSolver
from controllers.pseudospectral.nodes import interpolation_matrix

__all__ = ["STATUS_MESSAGES", "OCPResult"]

STATUS_MESSAGES = {
    0: "converged: the change of the nodal states fell below tol",
    1: "iteration limit reached before convergence",
    2: "non-finite values (NaN or overflow) in the iteration",
    3: "diverging: the step norm grew without bound",
    4: "unresolved: the highest Legendre coefficients are not small (a spurious fixed point)",
    5: "singular linear system",
    6: "control Hessian of the Hamiltonian not positive definite (Newton step undefined)",
    7: "active set cycling: the set of controls at their bounds kept returning to earlier sets",
    8: "line search failed: no step length down to the minimum made Newton's next step "
    "sufficiently shorter",
    9: "converged to a stationary point where the control Hessian of the Hamiltonian is not "
    "positive definite (Legendre-Clebsch condition violated: not a minimum)",
}


@dataclass(repr=False)
class OCPResult:
    """Solution of :func:`solve_ocp`, in the manner of scipy's ``solve_bvp`` result.

    Attributes
    ----------
    t : ndarray (K,)
        Collocation times t0 + T (s + 1) / 2 at the JGL nodes s.
    x, u, lam : ndarray (K, n), (K, m), (K, n)
        Nodal states, controls and costates.
    cost : float
        J of the nodal solution (quadrature with the integrals of the Lagrange basis).
    iterations : int
        Linear systems solved.
    step_norms : ndarray
        L2 norm of the change of the nodal states at each iteration.
    step_lengths : ndarray
        The line search's step length at each iteration (1 for a full Newton step).
    regularised_nodes : int
        How many times (nodes times iterations) an indefinite control Hessian was shifted to a
        positive definite one (``globalisation="line_search"``).
    damped_iterations : int
        Iterations whose control step was damped (Levenberg-Marquardt) after the line search
        had to shorten a step.
    success : bool
    status : int
        Key of :data:`STATUS_MESSAGES`.
    message : str
    tail_ratio : float or None
        Largest ratio, over states and controls, of the three highest Legendre coefficients to
        the largest one (computed for converged iterations): a resolution diagnostic.
    active : ndarray of bool (K, m) or None
        With control bounds: where the control is at a bound (the active set of the last
        iteration); None for a problem without bounds.
    control_bounds : (low, high) or None
        The problem's bounds; :meth:`interpolate` clips the controls to them.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    lam: np.ndarray
    cost: float
    iterations: int
    step_norms: np.ndarray
    success: bool
    status: int
    message: str
    nodes: np.ndarray = field(repr=False)
    linear_solver: ReusedLUSolver = field(repr=False)
    _barycentric: np.ndarray = field(repr=False)
    step_lengths: np.ndarray = field(default_factory=lambda: np.ones(0))
    regularised_nodes: int = 0
    damped_iterations: int = 0
    tail_ratio: float | None = None
    active: np.ndarray | None = None
    control_bounds: tuple | None = field(default=None, repr=False)

    @property
    def t0(self) -> float:
        return float(self.t[0])

    @property
    def horizon(self) -> float:
        return float(self.t[-1] - self.t[0])

    def _node_coordinate(self, t):
        return 2.0 * (np.asarray(t, dtype=float) - self.t[0]) / self.horizon - 1.0

    def interpolate(self, t, *, costate=False):
        """States and controls (and costates if asked) interpolated at times ``t``.

        Returns ``(x, u)`` or ``(x, u, lam)`` with a leading axis of len(t) (none for a scalar
        t). Times outside [t0, t0 + T] are clamped to the horizon: a polynomial extrapolates badly.
        With control bounds the interpolated controls are clipped to them (the polynomial
        through bounded nodal values can overshoot between the nodes).
        """
        scalar = np.ndim(t) == 0
        s = self._node_coordinate(np.atleast_1d(t))
        np.clip(s, -1.0, 1.0, out=s)
        basis = interpolation_matrix(self.nodes, s, self._barycentric)
        out = [basis @ self.x, basis @ self.u] + ([basis @ self.lam] if costate else [])
        if self.control_bounds is not None:
            np.clip(out[1], *self.control_bounds, out=out[1])
        return tuple(v[0] for v in out) if scalar else tuple(out)

    def __repr__(self):
        return (
            f"OCPResult(success={self.success}, status={self.status}, message={self.message!r}, "
            f"cost={self.cost:.10g}, iterations={self.iterations}, degree={len(self.t) - 1})"
        )
