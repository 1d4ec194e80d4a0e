"""Compiled (numba) callbacks of the rigid-rod tether model, eq. (28), for real batches.

The same formulas as the numpy reference in :mod:`tether_env.physics.rigid_tether`
(``_dynamics_numpy``, ``_jacobians_numpy``, ``_lagrangian_hessian_numpy``), written as one loop
over the rows: at the solver's batch size (a few tens of nodes) the reference's cost is numpy's
per-call overhead (~30 µs per callback), the kernel's is the arithmetic. The public functions of
:mod:`~tether_env.physics.rigid_tether` call these for C-contiguous float64 input of the expected
shapes and the reference otherwise (complex input for complex-step differentiation, broadcasting).
"""

import math

import numpy as np
from numba import njit

__all__ = ["dynamics_rows", "jacobian_rows", "lagrangian_hessian_rows"]

_JIT = {"cache": True, "error_model": "numpy"}  # IEEE results (inf, nan), no Python exceptions


@njit(**_JIT)
def dynamics_rows(x, u, out):
    """f(x, u) of each row into ``out`` (K, 4); x (K, 4), u (K, 1)."""
    for k in range(x.shape[0]):
        theta, rate, lam, lam_rate = x[k, 0], x[k, 1], x[k, 2], x[k, 3]
        s, c = math.sin(theta), math.cos(theta)
        orbit_rate = rate + 1.0
        out[k, 0] = rate
        out[k, 1] = -2.0 * orbit_rate * lam_rate / lam - 3.0 * s * c
        out[k, 2] = lam_rate
        out[k, 3] = lam * (orbit_rate * orbit_rate + 3.0 * c * c - 1.0) - u[k, 0]


@njit(**_JIT)
def jacobian_rows(x, a, b):
    """(A, B) = (df/dx, df/du) of each row into zeroed ``a`` (K, 4, 4) and ``b`` (K, 4, 1)."""
    for k in range(x.shape[0]):
        theta, rate, lam, lam_rate = x[k, 0], x[k, 1], x[k, 2], x[k, 3]
        s, c = math.sin(theta), math.cos(theta)
        orbit_rate = rate + 1.0
        a[k, 0, 1] = 1.0
        a[k, 1, 0] = -3.0 * (c * c - s * s)
        a[k, 1, 1] = -2.0 * lam_rate / lam
        a[k, 1, 2] = 2.0 * orbit_rate * lam_rate / (lam * lam)
        a[k, 1, 3] = -2.0 * orbit_rate / lam
        a[k, 2, 3] = 1.0
        a[k, 3, 0] = -6.0 * lam * s * c
        a[k, 3, 1] = 2.0 * lam * orbit_rate
        a[k, 3, 2] = orbit_rate * orbit_rate + 3.0 * c * c - 1.0
        b[k, 3, 0] = -1.0


@njit(**_JIT)
def lagrangian_hessian_rows(x, costate, h):
    """H_xx = sum_i costate_i Hess f_i of each row into zeroed ``h`` (K, 4, 4).

    H_xu and H_uu are zero (u enters linearly), so only H_xx is computed here.
    """
    for k in range(x.shape[0]):
        theta, rate, lam_len, lam_rate = x[k, 0], x[k, 1], x[k, 2], x[k, 3]
        mu_rate, mu_len_rate = costate[k, 1], costate[k, 3]
        s2, c2 = math.sin(2.0 * theta), math.cos(2.0 * theta)
        orbit_rate = rate + 1.0
        inverse = 1.0 / lam_len
        h[k, 0, 0] = 6.0 * (mu_rate * s2 - mu_len_rate * lam_len * c2)
        h[k, 0, 2] = h[k, 2, 0] = -3.0 * mu_len_rate * s2
        h[k, 1, 1] = 2.0 * mu_len_rate * lam_len
        h[k, 1, 2] = h[k, 2, 1] = 2.0 * (
            mu_rate * lam_rate * inverse * inverse + mu_len_rate * orbit_rate
        )
        h[k, 1, 3] = h[k, 3, 1] = -2.0 * mu_rate * inverse
        h[k, 2, 2] = -4.0 * mu_rate * orbit_rate * lam_rate * (inverse * inverse * inverse)
        h[k, 2, 3] = h[k, 3, 2] = 2.0 * mu_rate * orbit_rate * inverse * inverse


def real_rows(*arrays: np.ndarray, columns: tuple[int, ...]) -> bool:
    """Whether every array is a C-contiguous float64 (K, columns[i]) batch with one K.

    Parameters
    ----------
    arrays : ndarray
        The callback's inputs.
    columns : tuple of int
        The number of columns each must have.
    """
    rows = None
    for a, width in zip(arrays, columns, strict=True):
        if not (
            isinstance(a, np.ndarray)
            and a.dtype == np.float64
            and a.ndim == 2
            and a.shape[1] == width
            and a.flags.c_contiguous
        ):
            return False
        if rows is None:
            rows = a.shape[0]
        elif a.shape[0] != rows:
            return False
    return True
