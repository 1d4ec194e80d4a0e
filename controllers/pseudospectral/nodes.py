"""Jacobi-Gauss-Lobatto nodes, barycentric interpolation, differentiation and quadrature.

Everything here is independent of any plant or optimal control problem.

The N+1 Jacobi-Gauss-Lobatto (JGL) nodes on [-1, 1] are -1, +1 and the N-1 zeros of
d/dx P_N^(alpha,beta), i.e. of P_{N-1}^(alpha+1, beta+1). The differentiation matrix is built in
barycentric form (Williams' printed eq. 15 is garbled; the barycentric construction is exact for
any node set), and the quadrature weights are the integrals of the Lagrange basis polynomials,
which is what a cost integral of nodal values needs for every alpha, beta (the Jacobi-weighted
Gauss-Lobatto weights would integrate the integrand times (1-s)^alpha (1+s)^beta instead).
"""

import numbers
from functools import lru_cache

import numpy as np
from scipy import special

__all__ = [
    "jgl_nodes",
    "barycentric_weights",
    "differentiation_matrix",
    "quadrature_weights",
    "interpolation_matrix",
    "interpolate",
]


MAX_DEGREE = 1000
"""Largest polynomial degree accepted: far beyond any use (the solver's dense system grows as
the square of it), low enough that a mistyped degree fails with a message, not a MemoryError."""


def _is_real(value) -> bool:
    return isinstance(value, numbers.Real | np.ndarray) and not isinstance(value, bool | np.bool_)


def _check_degree_and_parameters(degree, alpha, beta):
    for name, value in (("degree", degree), ("alpha", alpha), ("beta", beta)):
        if not (_is_real(value) and np.ndim(value) == 0 and np.asarray(value).dtype.kind in "iuf"):
            raise TypeError(f"{name} must be a real number, got {type(value).__name__} {value!r}")
    if not np.isfinite(degree) or int(degree) != degree or not 2 <= degree <= MAX_DEGREE:
        raise ValueError(f"degree must be an integer in [2, {MAX_DEGREE}], got {degree!r}")
    for name, value in (("alpha", alpha), ("beta", beta)):
        if not np.isfinite(value) or value <= -1.0:
            raise ValueError(f"{name} must be a finite number > -1, got {value!r}")


@lru_cache(maxsize=64)
def _cached_nodes(degree, alpha, beta):
    interior, _ = special.roots_jacobi(degree - 1, alpha + 1.0, beta + 1.0)
    # One Newton polish on P_{N-1}^(a+1,b+1): scipy's roots carry ~1e-13 error at large N.
    n, a, b = degree - 1, alpha + 1.0, beta + 1.0
    value = special.eval_jacobi(n, a, b, interior)
    slope = 0.5 * (n + a + b + 1.0) * special.eval_jacobi(n - 1, a + 1.0, b + 1.0, interior)
    interior = np.sort(interior - value / slope)
    nodes = np.concatenate(([-1.0], interior, [1.0]))
    nodes.setflags(write=False)
    return nodes


def jgl_nodes(degree: int, alpha: float = 0.0, beta: float = 0.0) -> np.ndarray:
    """The ``degree + 1`` Jacobi-Gauss-Lobatto nodes in ascending order, from -1 to 1."""
    _check_degree_and_parameters(degree, alpha, beta)
    try:
        with np.errstate(all="ignore"):  # extreme parameters are reported just below
            nodes = _cached_nodes(int(degree), float(alpha), float(beta))
    except (ValueError, np.linalg.LinAlgError):  # scipy's eigensolver on non-finite data
        nodes = np.array([np.nan])
    if not (np.all(np.isfinite(nodes)) and np.all(np.diff(nodes) > 0)):
        raise ValueError(
            f"alpha = {alpha!r}, beta = {beta!r} give degenerate nodes at degree {degree} (not "
            "finite or not distinct); use moderate Jacobi parameters"
        )
    return nodes


def barycentric_weights(nodes: np.ndarray) -> np.ndarray:
    """Barycentric weights w_j = 1 / prod_{k != j} (x_j - x_k), scaled to max |w| = 1."""
    nodes = np.asarray(nodes, dtype=float)
    diff = nodes[:, None] - nodes[None, :]
    np.fill_diagonal(diff, 1.0)
    # Sum logs rather than multiply: the raw products under/overflow for large degree.
    log_magnitude = -np.sum(np.log(np.abs(diff)), axis=1)
    sign = np.prod(np.sign(diff), axis=1)
    return sign * np.exp(log_magnitude - log_magnitude.max())


def differentiation_matrix(nodes: np.ndarray) -> np.ndarray:
    """Matrix D with (D v)_i = p'(x_i) for the interpolating polynomial p of the values v."""
    nodes = np.asarray(nodes, dtype=float)
    w = barycentric_weights(nodes)
    diff = nodes[:, None] - nodes[None, :]
    np.fill_diagonal(diff, 1.0)
    d = (w[None, :] / w[:, None]) / diff
    np.fill_diagonal(d, 0.0)
    # Negative row sum: D applied to a constant is exactly zero, which also reduces rounding.
    np.fill_diagonal(d, -d.sum(axis=1))
    return d


def interpolation_matrix(nodes: np.ndarray, s: np.ndarray, weights=None) -> np.ndarray:
    """Matrix L with L[i, j] = ell_j(s_i), the Lagrange basis at the points s.

    ``weights`` are the nodes' barycentric weights, when the caller already has them.
    """
    nodes = np.asarray(nodes, dtype=float)
    s = np.atleast_1d(np.asarray(s, dtype=float))
    w = barycentric_weights(nodes) if weights is None else weights
    diff = s[:, None] - nodes[None, :]
    # Points on a node (a warm start's last point is clamped onto one) get the unit row; the
    # fix-ups go through the few indices, boolean masks would cost more than the rest.
    rows, columns = np.nonzero(diff == 0.0)
    diff[rows, columns] = 1.0
    terms = w[None, :] / diff
    matrix = terms / terms.sum(axis=1, keepdims=True)
    matrix[rows] = 0.0
    matrix[rows, columns] = 1.0
    return matrix


def interpolate(nodes: np.ndarray, values: np.ndarray, s) -> np.ndarray:
    """Evaluate the interpolating polynomial of nodal ``values`` (K, ...) at the points ``s``."""
    values = np.asarray(values)
    matrix = interpolation_matrix(nodes, s)
    return np.tensordot(matrix, values, axes=(1, 0))


def quadrature_weights(nodes: np.ndarray) -> np.ndarray:
    """Weights q_j = integral over [-1, 1] of ell_j, exact for polynomials of degree <= N."""
    nodes = np.asarray(nodes, dtype=float)
    gauss_points, gauss_weights = special.roots_legendre(len(nodes) // 2 + 1)
    return gauss_weights @ interpolation_matrix(nodes, gauss_points)
