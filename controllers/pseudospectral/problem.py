"""The optimal control problem of Williams' eq. (1)-(2), with validated data.

J = 1/2 (M_f x(t+T) - psi)^T S_f (M_f x(t+T) - psi) + phi(x(t+T))
  + int_t^{t+T} 1/2 [x - x_d; u - u_d]^T [[Q, N], [N^T, R]] [x - x_d; u - u_d] + L(x, u, tau) dtau
subject to  x' = f(x, u, tau),  x(t) = x0  (and optionally low <= u <= high); the general
terms L and phi are optional (zero by default).
"""

import copy
import numbers
from collections.abc import Callable

import numpy as np

from controllers.numdiff import jacobian

__all__ = ["OptimalControlProblem"]


def real_scalar(name: str, value) -> float:
    """``value`` as a float; TypeError naming ``name`` unless it is a real number (not a bool)."""
    is_real = isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)
    if not is_real and not (
        isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf"
    ):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__} {value!r}")
    return float(value)


def integer_at_least(name: str, value, minimum: int) -> int:
    """``value`` as an int >= minimum (integral floats accepted); TypeError / ValueError naming
    ``name`` otherwise."""
    number = real_scalar(name, value)
    if not (np.isfinite(number) and number == int(number) and number >= minimum):
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(number)


def float_array(name: str, value, **kwargs) -> np.ndarray:
    """``np.array(value, dtype=float)``; TypeError naming ``name`` if it is not numeric."""
    if isinstance(value, str | bytes):
        raise TypeError(f"{name} must be numeric, got {type(value).__name__} {value!r}")
    try:
        return np.array(value, dtype=float, **kwargs)
    except (TypeError, ValueError) as error:
        raise TypeError(f"{name} must be a numeric array, got {value!r} ({error})") from None


def checked_output(name: str, value, shape: tuple, called_with: str) -> np.ndarray:
    """A user callback's return value, checked once: a real array of ``shape``.

    The message says what was expected and what came back; ``called_with`` describes the
    arguments the callback received.
    """
    array = np.asarray(value)
    if array.dtype.kind not in "biuf":
        raise TypeError(
            f"{name} must return a real array of shape {shape} when called with {called_with}, "
            f"returned dtype {array.dtype}"
        )
    if array.shape != shape:
        raise ValueError(
            f"{name} must return an array of shape {shape} when called with {called_with}, "
            f"returned shape {array.shape} (are the callbacks batched over the rows?)"
        )
    return array


def _finite_matrix(name, value, shape):
    if np.ndim(value) == 0 and shape[0] == shape[1]:  # a scalar weight: that times the identity
        matrix = real_scalar(name, value) * np.eye(shape[0])
    else:
        matrix = float_array(name, value, ndmin=2)
    if matrix.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {np.shape(value)}")
    if not np.all(np.isfinite(matrix)):
        raise ValueError(f"{name} contains NaN or inf")
    return matrix


def _symmetric_psd(name, matrix, definite=False):
    if not np.allclose(matrix, matrix.T, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(matrix).max())):
        raise ValueError(f"{name} must be symmetric")
    smallest = np.linalg.eigvalsh(matrix).min() if matrix.size else 0.0
    scale = max(1.0, np.abs(matrix).max())
    if definite and smallest <= 1e-14 * scale:
        raise ValueError(f"{name} must be positive definite (smallest eigenvalue {smallest:.3g})")
    if smallest < -1e-12 * scale:
        raise ValueError(
            f"{name} must be positive semidefinite (smallest eigenvalue {smallest:.3g})"
        )


def _reference(name, value, size):
    """A desired trajectory as a vectorised function of time returning (K, size)."""
    if value is None:
        constant = np.zeros(size)
    elif callable(value):
        return value
    else:
        constant = float_array(name, value).reshape(-1)
        if constant.shape != (size,):
            raise ValueError(
                f"{name} must have shape ({size},) or be callable, got {np.shape(value)}"
            )
        if not np.all(np.isfinite(constant)):
            raise ValueError(f"{name} contains NaN or inf")
    constant.setflags(write=False)
    return lambda t: np.broadcast_to(constant, (np.size(t), size))


def _control_bounds(value, m: int):
    """Validated box bounds on the control: None, or read-only float arrays (low, high) (m,).

    Each bound is a scalar (the same for every component) or an array of shape (m,); -inf /
    inf leave a side of a component unbounded. ValueError for a wrong shape, a NaN, low > high,
    low = +inf or high = -inf; TypeError for what is not a pair of numbers or arrays.
    """
    if value is None:
        return None
    if isinstance(value, str | bytes) or not isinstance(value, tuple | list) or len(value) != 2:
        raise TypeError(
            f"control_bounds must be None or a pair (low, high), got {type(value).__name__} "
            f"{value!r}"
        )
    sides = []
    for name, side in zip(("low", "high"), value, strict=True):
        array = float_array(f"control_bounds {name}", side)
        if array.ndim == 0:
            array = np.full(m, float(array))
        if array.shape != (m,):
            raise ValueError(
                f"control_bounds {name} must be a scalar or have shape ({m},), got {array.shape}"
            )
        if np.isnan(array).any():
            raise ValueError(f"control_bounds {name} contains NaN: {array}")
        array.setflags(write=False)
        sides.append(array)
    low, high = sides
    if np.any(low > high):
        raise ValueError(f"control_bounds need low <= high, got low {low} and high {high}")
    if np.any(low == np.inf) or np.any(high == -np.inf):
        raise ValueError(
            f"control_bounds admit no control: low {low} contains +inf or high {high} -inf"
        )
    return low, high


class OptimalControlProblem:
    """A nonlinear optimal control problem over a finite horizon: a quadratic cost, optionally
    plus general running and terminal costs.

    Parameters
    ----------
    dynamics : callable
        ``dynamics(x, u, t)`` with x of shape (K, n), u (K, m), t (K,), returning x' (K, n).
    n_states, n_controls : int
        n and m.
    horizon : float
        T > 0, the length of the horizon.
    Q : array_like (n, n)
        Symmetric positive semidefinite state weight (a scalar means that times identity).
    R : array_like (m, m)
        Symmetric positive definite control weight (positive semidefinite with a
        ``running_cost``, whose own curvature in u may make the control Hessian definite).
    cross_weight : array_like (n, m), optional
        N, the state-control cross weight (default zero). The running-cost matrix
        [[Q, N], [N^T, R]] must be positive semidefinite.
    terminal_weight : array_like (p, p), optional
        S_f, symmetric positive semidefinite (default zero).
    terminal_map : array_like (p, n), optional
        M_f with p <= n (default identity).
    terminal_target : array_like (p,), optional
        psi (default zero).
    x_desired, u_desired : array_like or callable, optional
        Desired state (n,) and control (m,), or functions of t (K,) returning (K, n) / (K, m).
    jacobians : callable, optional
        ``jacobians(x, u, t) -> (A, B)`` of shapes (K, n, n), (K, n, m). When omitted they are
        computed numerically: complex step where the dynamics accept complex input, central
        differences otherwise.
    lagrangian_hessian : callable, optional
        ``lagrangian_hessian(x, u, t, lam) -> (H_xx, H_xu, H_uu)``, the blocks of
        sum_i lam_i Hess f_i, used by Newton's method. When omitted it is computed numerically
        from the Jacobians (see :meth:`lagrangian_hessian`).
    control_bounds : (low, high), optional
        Box bounds low <= u <= high, each a scalar or an array (m,), with -inf / inf for an
        unbounded side (default None: no bounds). :func:`solve_ocp` respects them exactly at every
        collocation node by the minimum principle (the docs' "Control bounds").
    running_cost : callable, optional
        ``running_cost(x, u, t) -> (K,)``, L batched like the dynamics, added to the quadratic
        running cost.
    terminal_cost : callable, optional
        ``terminal_cost(x) -> (K,)``, phi batched over rows of x (K, n) (the solver calls it
        with the final state as one row), added to the quadratic terminal cost.
    running_cost_derivatives : callable, optional
        ``(x, u, t) -> (L_x (K, n), L_u (K, m), L_xx (K, n, n), L_xu (K, n, m), L_uu (K, m, m))``.
        When omitted: complex-step gradients where ``running_cost`` accepts complex input,
        central differences otherwise, and second derivatives by central differences of that
        gradient.
    terminal_cost_derivatives : callable, optional
        ``(x) -> (phi_x (K, n), phi_xx (K, n, n))`` for rows x (K, n); numerical when omitted,
        as for the running cost.

    Errors and fallbacks
    --------------------
    Invalid data raise at construction: TypeError for an argument of the wrong type (a
    non-callable model, a string weight), ValueError for a wrong shape, a non-finite entry or a
    weight that is not (semi)definite; the message names the argument. The callbacks cannot
    be checked before there is a trajectory to call them on, so :func:`solve_ocp` checks their
    outputs once, on the first iteration of the first solve (:meth:`check_outputs`): a return
    value of the wrong shape (e.g. dynamics that are not batched over rows) or dtype raises a
    ValueError / TypeError saying what was expected and what came back. Later calls are not
    checked (no cost per iteration). Non-finite values are not an error of the arguments:
    the solve reports them as a failed :class:`OCPResult` (status 2).
    """

    def __init__(
        self,
        dynamics: Callable,
        n_states: int,
        n_controls: int,
        horizon: float,
        Q,
        R,
        *,
        cross_weight=None,
        terminal_weight=None,
        terminal_map=None,
        terminal_target=None,
        x_desired=None,
        u_desired=None,
        jacobians: Callable | None = None,
        lagrangian_hessian: Callable | None = None,
        control_bounds=None,
        running_cost: Callable | None = None,
        terminal_cost: Callable | None = None,
        running_cost_derivatives: Callable | None = None,
        terminal_cost_derivatives: Callable | None = None,
    ):
        if not callable(dynamics):
            raise TypeError(f"dynamics must be callable, got {type(dynamics).__name__}")
        for name, value in (("jacobians", jacobians), ("lagrangian_hessian", lagrangian_hessian)):
            if value is not None and not callable(value):
                raise TypeError(f"{name} must be callable or None, got {type(value).__name__}")
        n = integer_at_least("n_states", n_states, 1)
        m = integer_at_least("n_controls", n_controls, 1)
        horizon = real_scalar("horizon", horizon)
        if not (np.isfinite(horizon) and horizon > 0):
            raise ValueError(f"horizon must be a finite number > 0, got {horizon!r}")
        self.dynamics = dynamics
        self.n_states, self.n_controls, self.horizon = n, m, horizon
        # costs.py checks its callables' outputs with this module's checked_output.
        from controllers.pseudospectral.costs import GeneralCost

        general = GeneralCost(
            n, m, running_cost, terminal_cost, running_cost_derivatives, terminal_cost_derivatives
        )
        # None keeps the quadratic problem's solve exactly as it is without general terms.
        self.general_cost = (
            general if running_cost is not None or terminal_cost is not None else None
        )
        self.Q = _finite_matrix("Q", Q, (n, n))
        _symmetric_psd("Q", self.Q)
        self.R = _finite_matrix("R", R, (m, m))
        _symmetric_psd("R", self.R, definite=running_cost is None)
        self.cross_weight = (
            np.zeros((n, m))
            if cross_weight is None
            else _finite_matrix("cross_weight", cross_weight, (n, m))
        )
        running = np.block([[self.Q, self.cross_weight], [self.cross_weight.T, self.R]])
        _symmetric_psd("[[Q, cross_weight], [cross_weight^T, R]]", running)
        self.terminal_map = (
            np.eye(n)
            if terminal_map is None
            else float_array("terminal_map", terminal_map, ndmin=2)
        )
        p = self.terminal_map.shape[0]
        if self.terminal_map.ndim != 2 or self.terminal_map.shape != (p, n) or p > n:
            raise ValueError(
                f"terminal_map must have shape (p, {n}) with p <= {n}, "
                f"got {self.terminal_map.shape}"
            )
        if not np.all(np.isfinite(self.terminal_map)):
            raise ValueError("terminal_map contains NaN or inf")
        self.terminal_weight = (
            np.zeros((p, p))
            if terminal_weight is None
            else _finite_matrix("terminal_weight", terminal_weight, (p, p))
        )
        _symmetric_psd("terminal_weight", self.terminal_weight)
        target = (
            np.zeros(p)
            if terminal_target is None
            else float_array("terminal_target", terminal_target)
        )
        if target.shape != (p,) or not np.all(np.isfinite(target)):
            raise ValueError(
                f"terminal_target must be a finite array of shape ({p},), got shape {target.shape}"
            )
        self.terminal_target = target
        self.x_desired = _reference("x_desired", x_desired, n)
        self.u_desired = _reference("u_desired", u_desired, m)
        self._jacobians = jacobians
        self._lagrangian_hessian = lagrangian_hessian
        self.control_bounds = _control_bounds(control_bounds, m)
        # Which callbacks have passed the one-time check of their outputs (see check_outputs).
        self._checked: set[str] = set()

    def with_control_bounds(self, control_bounds) -> "OptimalControlProblem":
        """A copy of this problem with other ``control_bounds`` (validated as in the constructor;
        None removes them). The copy shares the callbacks and the weights (read only)."""
        bounded = copy.copy(self)
        bounded.control_bounds = _control_bounds(control_bounds, self.n_controls)
        bounded._checked = set(self._checked)
        return bounded

    @property
    def has_analytic_jacobians(self) -> bool:
        return self._jacobians is not None

    def check_outputs(self, name: str, x, u, t, lam=None):
        """Evaluate callback ``name`` at rows (x, u, t) and check its output once.

        ``name`` is "references" (x_desired(t), u_desired(t)), "dynamics", "jacobians" or
        "lagrangian_hessian". Returns the callback's value, validated (shape and real dtype)
        on the first call for this problem and passed through unchecked afterwards; numerical
        derivatives are checked through the dynamics calls they make (which must be batched:
        they come with many more rows than the trajectory).
        """
        if name in self._checked:
            return self._evaluate(name, x, u, t, lam)
        k, n, m = len(t), self.n_states, self.n_controls
        rows = self._rows_message(k)
        if name == "references":
            values = (
                checked_output("x_desired", self.x_desired(t), (k, n), f"t ({k},)"),
                checked_output("u_desired", self.u_desired(t), (k, m), f"t ({k},)"),
            )
            for label, value in zip(("x_desired", "u_desired"), values, strict=True):
                if not np.isfinite(value).all():
                    raise ValueError(f"{label} returned NaN or inf at t = {t}")
        elif name == "dynamics":
            values = checked_output("dynamics", self.dynamics(x, u, t), (k, n), rows)
        else:
            values = self._evaluate(name, x, u, t, lam, check=True)
            shapes = {
                "jacobians": ((k, n, n), (k, n, m)),
                "lagrangian_hessian": ((k, n, n), (k, n, m), (k, m, m)),
            }[name]
            if not isinstance(values, tuple | list) or len(values) != len(shapes):
                raise TypeError(
                    f"{name} must return a tuple of {len(shapes)} arrays of shapes {shapes} "
                    f"when called with {rows}, returned {type(values).__name__}"
                )
            values = tuple(
                checked_output(f"{name}[{i}]", v, shape, rows)
                for i, (v, shape) in enumerate(zip(values, shapes, strict=True))
            )
        self._checked.add(name)
        return values

    def _evaluate(self, name, x, u, t, lam, check=False):
        if name == "references":
            return self.x_desired(t), self.u_desired(t)
        if name == "dynamics":
            return self.dynamics(x, u, t)
        if name == "jacobians":
            return self._jacobians_at(x, u, t, check)
        return self._lagrangian_hessian_at(x, u, t, lam, check)

    def jacobians(self, x, u, t):
        """(A, B) at every row: analytic when given, numerical otherwise."""
        return self._jacobians_at(x, u, t, check=False)

    def lagrangian_hessian(self, x, u, t, lam):
        """Blocks of sum_i lam_i Hess f_i: (H_xx, H_xu, H_uu) of shapes (K,n,n), (K,n,m), (K,m,m).

        Analytic when given; otherwise the Jacobian of z = (x, u) -> [A(z)^T lam, B(z)^T lam]:
        with analytic Jacobians the outer derivative is a complex step (exact), otherwise the
        inner Jacobian already is one, so the outer one takes central differences.
        """
        return self._lagrangian_hessian_at(x, u, t, lam, check=False)

    def _rows_message(self, rows):
        return f"x ({rows}, {self.n_states}), u ({rows}, {self.n_controls}), t ({rows},)"

    def _jacobians_at(self, x, u, t, check):
        """:meth:`jacobians`; with ``check``, the batched calls inside are checked too."""
        if self._jacobians is not None:
            return self._jacobians(x, u, t)
        n = self.n_states
        stacked = np.concatenate([x, u], axis=1)
        k = x.shape[0]

        def rhs(z):
            copies = z.shape[0] // k
            value = self.dynamics(z[:, :n], z[:, n:], np.tile(t, copies))
            if check and np.shape(value) != (z.shape[0], n):
                rows = z.shape[0]
                raise ValueError(
                    f"dynamics must return an array of shape ({rows}, {n}) when called with "
                    f"{self._rows_message(rows)} (the numerical Jacobians evaluate all "
                    f"perturbed rows in one call), returned shape {np.shape(value)}"
                )
            return value

        jac = jacobian(rhs, stacked)
        return jac[:, :, :n], jac[:, :, n:]

    def _lagrangian_hessian_at(self, x, u, t, lam, check):
        """:meth:`lagrangian_hessian`; with ``check``, the batched calls inside are checked."""
        if self._lagrangian_hessian is not None:
            return self._lagrangian_hessian(x, u, t, lam)
        n, m = self.n_states, self.n_controls
        k = x.shape[0]

        def gradient(z):
            copies = z.shape[0] // k
            a, b = self._jacobians_at(z[:, :n], z[:, n:], np.tile(t, copies), check)
            if check and (np.shape(a), np.shape(b)) != ((z.shape[0], n, n), (z.shape[0], n, m)):
                rows = z.shape[0]
                raise ValueError(
                    f"jacobians must return arrays of shapes ({rows}, {n}, {n}) and "
                    f"({rows}, {n}, {m}) when called with {self._rows_message(rows)} (the "
                    f"numerical Hessian evaluates all perturbed rows in one call), returned "
                    f"shapes {np.shape(a)} and {np.shape(b)}"
                )
            lam_rows = np.tile(lam, (copies, 1))
            return np.concatenate(
                [np.einsum("kij,ki->kj", a, lam_rows), np.einsum("kij,ki->kj", b, lam_rows)],
                axis=1,
            )

        method = "auto" if self.has_analytic_jacobians else "central"
        hess = jacobian(gradient, np.concatenate([x, u], axis=1), method=method)
        hess = 0.5 * (hess + np.swapaxes(hess, 1, 2))
        return hess[:, :n, :n], hess[:, :n, n:], hess[:, n:, n:]
