"""General (non-quadratic) running and terminal costs of an optimal control problem, with
their derivatives: analytic when the problem has them, numerical otherwise.

The running cost L(x, u, t) is batched like the dynamics (x (K, n), u (K, m), t (K,) ->
(K,)); so is the terminal cost phi(x) (x (K, n) -> (K,), called with the one final state as a
row), so that a numerical derivative evaluates all its perturbed points in one call. Gradients
are complex-step derivatives where the callable accepts complex input, central differences
otherwise (:mod:`controllers.numdiff`); second derivatives are central differences of that
gradient (the same rule as the problem's numerical Lagrangian Hessian).
"""

from typing import NamedTuple

import numpy as np

from controllers.numdiff import jacobian
from controllers.pseudospectral.problem import checked_output

__all__ = ["CostDerivatives", "GeneralCost"]


def _checked_tuple(name, values, shapes, called_with):
    if not isinstance(values, tuple | list) or len(values) != len(shapes):
        raise TypeError(
            f"{name} must return a tuple of {len(shapes)} arrays of shapes {shapes} when called "
            f"with {called_with}, returned {type(values).__name__}"
        )
    return tuple(
        checked_output(f"{name}[{i}]", v, shape, called_with)
        for i, (v, shape) in enumerate(zip(values, shapes, strict=True))
    )


class CostDerivatives(NamedTuple):
    """The running cost's derivatives at the rows of one iterate."""

    gradient: tuple  # (L_x (K, n), L_u (K, m))
    hessians: tuple  # (L_xx (K, n, n), L_xu (K, n, m), L_uu (K, m, m))


class GeneralCost:
    """The running cost L and terminal cost phi added to a problem's quadratic cost.

    Each callable is checked once, on its first call (shapes and real dtype, the message naming
    it); later calls pass through. Either cost may be None (zero).
    """

    def __init__(
        self, n_states, n_controls, running_cost, terminal_cost, running_derivatives,
        terminal_derivatives,
    ):  # fmt: skip
        for name, value in (
            ("running_cost", running_cost),
            ("terminal_cost", terminal_cost),
            ("running_cost_derivatives", running_derivatives),
            ("terminal_cost_derivatives", terminal_derivatives),
        ):
            if value is not None and not callable(value):
                raise TypeError(f"{name} must be callable or None, got {type(value).__name__}")
        if running_derivatives is not None and running_cost is None:
            raise ValueError("running_cost_derivatives needs the running_cost it differentiates")
        if terminal_derivatives is not None and terminal_cost is None:
            raise ValueError("terminal_cost_derivatives needs the terminal_cost it differentiates")
        self.n, self.m = n_states, n_controls
        self.running_cost = running_cost
        self.terminal_cost = terminal_cost
        self._running_derivatives = running_derivatives
        self._terminal_derivatives = terminal_derivatives
        self._checked: set[str] = set()

    def _rows(self, rows, with_controls=True):
        if not with_controls:
            return f"x ({rows}, {self.n})"
        return f"x ({rows}, {self.n}), u ({rows}, {self.m}), t ({rows},)"

    def _check(self, name, check, *args):
        """``check(*args)`` on the first call of callable ``name``; the value unchanged after."""
        if name in self._checked:
            return args[1]
        value = check(*args)
        self._checked.add(name)
        return value

    # --- running cost --------------------------------------------------------------------------
    def running_values(self, x, u, t):
        """L at every row (K,); zeros without a running cost."""
        if self.running_cost is None:
            return np.zeros(len(t))
        value = self.running_cost(x, u, t)
        return self._check(
            "running_cost", checked_output, "running_cost", value, (len(t),), self._rows(len(t))
        )

    def running_at(self, x, u, t) -> CostDerivatives:
        """The running cost's derivatives at rows (x, u, t)."""
        k, n, m = len(t), self.n, self.m
        if self.running_cost is None:
            zero = np.zeros
            return CostDerivatives(
                (zero((k, n)), zero((k, m))), (zero((k, n, n)), zero((k, n, m)), zero((k, m, m)))
            )
        if self._running_derivatives is not None:
            name = "running_cost_derivatives"
            shapes = ((k, n), (k, m), (k, n, n), (k, n, m), (k, m, m))
            values = self._running_derivatives(x, u, t)
            values = self._check(name, _checked_tuple, name, values, shapes, self._rows(k))
            return CostDerivatives(tuple(values[:2]), tuple(values[2:]))
        stacked = np.concatenate([x, u], axis=1)
        gradient = self._running_gradient(t)
        full = gradient(stacked)
        hess = jacobian(gradient, stacked, method="central")
        hess = 0.5 * (hess + np.swapaxes(hess, 1, 2))
        return CostDerivatives(
            (full[:, :n], full[:, n:]), (hess[:, :n, :n], hess[:, :n, n:], hess[:, n:, n:])
        )

    def _running_gradient(self, t):
        """z = [x, u] (copies * K rows) -> the gradient of L at every row, numerically."""
        k, n = len(t), self.n

        def values(z):
            rows = z.shape[0]
            value = np.asarray(self.running_cost(z[:, :n], z[:, n:], np.tile(t, rows // k)))
            if value.shape != (rows,):
                raise ValueError(
                    f"running_cost must return an array of shape ({rows},) when called with "
                    f"{self._rows(rows)} (its numerical derivatives evaluate all perturbed rows "
                    f"in one call), returned shape {value.shape}"
                )
            return value[:, None]

        return lambda z: jacobian(values, z)[:, 0, :]

    # --- terminal cost -------------------------------------------------------------------------
    def terminal_value(self, x_final) -> float:
        """phi(x(t + T)); 0 without a terminal cost."""
        if self.terminal_cost is None:
            return 0.0
        value = self.terminal_cost(x_final[None, :])
        value = self._check(
            "terminal_cost", checked_output, "terminal_cost", value, (1,), self._rows(1, False)
        )
        return float(np.asarray(value)[0])

    def terminal_at(self, x_final, hessian=True):
        """(phi_x (n,), phi_xx (n, n) or None unless ``hessian``) at the final state."""
        n = self.n
        if self.terminal_cost is None:
            return np.zeros(n), np.zeros((n, n))
        row = x_final[None, :]
        if self._terminal_derivatives is not None:
            name = "terminal_cost_derivatives"
            values = self._terminal_derivatives(row)
            values = self._check(
                name, _checked_tuple, name, values, ((1, n), (1, n, n)), self._rows(1, False)
            )
            return np.asarray(values[0])[0], np.asarray(values[1])[0]

        def values(z):
            value = np.asarray(self.terminal_cost(z))
            if value.shape != (z.shape[0],):
                raise ValueError(
                    f"terminal_cost must return an array of shape ({z.shape[0]},) when called "
                    f"with {self._rows(z.shape[0], False)} (its numerical derivatives evaluate "
                    f"all perturbed rows in one call), returned shape {value.shape}"
                )
            return value[:, None]

        def gradient(z):
            return jacobian(values, z)[:, 0, :]

        if not hessian:
            return gradient(row)[0], None
        hess = jacobian(gradient, row, method="central")[0]
        return gradient(row)[0], 0.5 * (hess + hess.T)
