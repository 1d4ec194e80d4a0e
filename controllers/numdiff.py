"""Batched numerical Jacobians: complex step where the function allows it, central differences
otherwise.

Both act on a batch: ``fun`` maps an array of shape (K, n) to (K, p) row by row, and the
Jacobian returned has shape (K, p, n). All 2n (or n) perturbed points go through ``fun`` in one
call, so the cost is one vectorised evaluation, not n Python calls.
"""

import numpy as np

__all__ = ["jacobian"]

_COMPLEX_STEP = 1e-30


def jacobian(fun, x, method="auto", rel_step=None):
    """Jacobian of a row-wise function at every row of ``x``.

    Parameters
    ----------
    fun : callable
        ``fun(X) -> Y`` with X of shape (k, n) and Y of shape (k, p), rows independent.
    x : array_like, shape (K, n)
        Points at which to differentiate.
    method : {"auto", "complex", "central"}
        "complex" uses the complex step (exact to rounding, needs ``fun`` to be analytic and
        to propagate complex input); "central" uses central differences; "auto" tries the
        complex step and falls back to central differences when ``fun`` rejects complex input
        or returns a real result.
    rel_step : float, optional
        Relative step for central differences (default eps**(1/3)).

    Returns
    -------
    ndarray, shape (K, p, n)
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 2:
        raise ValueError(f"x must have shape (K, n), got {x.shape}")
    if method not in ("auto", "complex", "central"):
        raise ValueError(f"method must be 'auto', 'complex' or 'central', got {method!r}")
    if method in ("auto", "complex"):
        try:
            return _complex_step(fun, x)
        except (TypeError, ValueError, np.exceptions.ComplexWarning):
            if method == "complex":
                raise
    return _central(fun, x, rel_step)


def _perturbed(x, steps):
    """Stack x + steps[j] e_j for every column j: shape (n, K, n)."""
    k, n = x.shape
    eye = np.eye(n, dtype=steps.dtype)
    return x[None, :, :] + steps.T[:, :, None] * eye[:, None, :]


def _complex_step(fun, x):
    k, n = x.shape
    points = _perturbed(x.astype(complex), np.full((k, n), 1j * _COMPLEX_STEP))
    values = np.asarray(fun(points.reshape(n * k, n)))
    if not np.iscomplexobj(values):
        raise TypeError("function returned a real array for complex input")
    p = values.shape[-1]
    return np.moveaxis(values.imag.reshape(n, k, p), 0, -1) / _COMPLEX_STEP


def _central(fun, x, rel_step):
    k, n = x.shape
    rel = np.cbrt(np.finfo(float).eps) if rel_step is None else rel_step
    h = rel * np.maximum(1.0, np.abs(x))
    # Make the step exactly representable so that (x + h) - (x - h) == 2h.
    h = (x + h) - x
    plus = _perturbed(x, h).reshape(n * k, n)
    minus = _perturbed(x, -h).reshape(n * k, n)
    values = np.asarray(fun(np.concatenate([plus, minus])), dtype=float)
    p = values.shape[-1]
    values = values.reshape(2, n, k, p)
    return np.moveaxis(values[0] - values[1], 0, -1) / (2.0 * h[:, None, :])
