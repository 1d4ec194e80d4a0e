"""The optimal control problem of Williams' eq. (1)-(2), with validated data.

J = 1/2 (M_f x(t+T) - psi)^T S_f (M_f x(t+T) - psi)
  + 1/2 int_t^{t+T} [x - x_d; u - u_d]^T [[Q, N], [N^T, R]] [x - x_d; u - u_d] dtau
subject to  x' = f(x, u, tau),  x(t) = x0.
"""

from collections.abc import Callable

import numpy as np

from controllers.numdiff import jacobian

__all__ = ["OptimalControlProblem"]


def _finite_matrix(name, value, shape):
    if np.ndim(value) == 0 and shape[0] == shape[1]:  # a scalar weight: that times the identity
        matrix = float(value) * np.eye(shape[0])
    else:
        matrix = np.array(value, dtype=float, ndmin=2)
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
        constant = np.array(value, dtype=float).reshape(-1)
        if constant.shape != (size,):
            raise ValueError(
                f"{name} must have shape ({size},) or be callable, got {np.shape(value)}"
            )
        if not np.all(np.isfinite(constant)):
            raise ValueError(f"{name} contains NaN or inf")
    constant.setflags(write=False)
    return lambda t: np.broadcast_to(constant, (np.size(t), size))


class OptimalControlProblem:
    """A nonlinear optimal control problem with quadratic cost over a finite horizon.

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
        Symmetric positive definite control weight.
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
    ):
        if not callable(dynamics):
            raise ValueError("dynamics must be callable")
        for name, value in (("jacobians", jacobians), ("lagrangian_hessian", lagrangian_hessian)):
            if value is not None and not callable(value):
                raise ValueError(f"{name} must be callable or None")
        for name, value in (("n_states", n_states), ("n_controls", n_controls)):
            if int(value) != value or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        n, m = int(n_states), int(n_controls)
        if not (np.isfinite(horizon) and horizon > 0):
            raise ValueError(f"horizon must be a finite number > 0, got {horizon!r}")
        self.dynamics = dynamics
        self.n_states, self.n_controls, self.horizon = n, m, float(horizon)
        self.Q = _finite_matrix("Q", Q, (n, n))
        _symmetric_psd("Q", self.Q)
        self.R = _finite_matrix("R", R, (m, m))
        _symmetric_psd("R", self.R, definite=True)
        self.cross_weight = (
            np.zeros((n, m))
            if cross_weight is None
            else _finite_matrix("cross_weight", cross_weight, (n, m))
        )
        running = np.block([[self.Q, self.cross_weight], [self.cross_weight.T, self.R]])
        _symmetric_psd("[[Q, cross_weight], [cross_weight^T, R]]", running)
        self.terminal_map = (
            np.eye(n) if terminal_map is None else np.array(terminal_map, dtype=float, ndmin=2)
        )
        p = self.terminal_map.shape[0]
        if self.terminal_map.shape != (p, n) or p > n:
            raise ValueError(f"terminal_map must have shape (p, {n}) with p <= {n}")
        if not np.all(np.isfinite(self.terminal_map)):
            raise ValueError("terminal_map contains NaN or inf")
        self.terminal_weight = (
            np.zeros((p, p))
            if terminal_weight is None
            else _finite_matrix("terminal_weight", terminal_weight, (p, p))
        )
        _symmetric_psd("terminal_weight", self.terminal_weight)
        target = np.zeros(p) if terminal_target is None else np.array(terminal_target, float)
        if target.shape != (p,) or not np.all(np.isfinite(target)):
            raise ValueError(f"terminal_target must be a finite array of shape ({p},)")
        self.terminal_target = target
        self.x_desired = _reference("x_desired", x_desired, n)
        self.u_desired = _reference("u_desired", u_desired, m)
        self._jacobians = jacobians
        self._lagrangian_hessian = lagrangian_hessian

    @property
    def has_analytic_jacobians(self) -> bool:
        return self._jacobians is not None

    def jacobians(self, x, u, t):
        """(A, B) at every row: analytic when given, numerical otherwise."""
        if self._jacobians is not None:
            return self._jacobians(x, u, t)
        n = self.n_states
        stacked = np.concatenate([x, u], axis=1)
        k = x.shape[0]

        def rhs(z):
            copies = z.shape[0] // k
            return self.dynamics(z[:, :n], z[:, n:], np.tile(t, copies))

        jac = jacobian(rhs, stacked)
        return jac[:, :, :n], jac[:, :, n:]

    def lagrangian_hessian(self, x, u, t, lam):
        """Blocks of sum_i lam_i Hess f_i: (H_xx, H_xu, H_uu) of shapes (K,n,n), (K,n,m), (K,m,m).

        Analytic when given; otherwise the Jacobian of z = (x, u) -> [A(z)^T lam, B(z)^T lam]:
        with analytic Jacobians the outer derivative is a complex step (exact), otherwise the
        inner Jacobian already is one, so the outer one takes central differences.
        """
        if self._lagrangian_hessian is not None:
            return self._lagrangian_hessian(x, u, t, lam)
        n = self.n_states
        k = x.shape[0]

        def gradient(z):
            copies = z.shape[0] // k
            a, b = self.jacobians(z[:, :n], z[:, n:], np.tile(t, copies))
            lam_rows = np.tile(lam, (copies, 1))
            return np.concatenate(
                [np.einsum("kij,ki->kj", a, lam_rows), np.einsum("kij,ki->kj", b, lam_rows)],
                axis=1,
            )

        method = "auto" if self.has_analytic_jacobians else "central"
        hess = jacobian(gradient, np.concatenate([x, u], axis=1), method=method)
        hess = 0.5 * (hess + np.swapaxes(hess, 1, 2))
        return hess[:, :n, :n], hess[:, :n, n:], hess[:, n:, n:]
