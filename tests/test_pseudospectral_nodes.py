"""JGL nodes, differentiation, quadrature and interpolation against closed forms."""

import numpy as np
import pytest
from scipy import special

from controllers.pseudospectral import (
    differentiation_matrix,
    interpolate,
    jgl_nodes,
    quadrature_weights,
)

PARAMETERS = [(0.0, 0.0), (0.94, 0.94), (-0.5, -0.5), (1.5, -0.3), (-0.9, 2.0)]


def random_polynomial(degree, seed=0):
    return np.polynomial.Polynomial(np.random.default_rng(seed).standard_normal(degree + 1))


@pytest.mark.parametrize("alpha,beta", PARAMETERS)
@pytest.mark.parametrize("degree", [2, 5, 30, 64])
def test_interior_nodes_are_zeros_of_the_derivative_of_the_jacobi_polynomial(degree, alpha, beta):
    nodes = jgl_nodes(degree, alpha, beta)
    assert nodes[0] == -1.0 and nodes[-1] == 1.0 and np.all(np.diff(nodes) > 0)
    # d/dx P_N^(a,b) is proportional to P_{N-1}^(a+1,b+1).
    residual = special.eval_jacobi(degree - 1, alpha + 1, beta + 1, nodes[1:-1])
    scale = np.abs(special.eval_jacobi(degree - 1, alpha + 1, beta + 1, np.linspace(-1, 1, 999)))
    assert np.abs(residual).max() <= 1e-12 * scale.max()


@pytest.mark.parametrize("alpha,beta", PARAMETERS)
@pytest.mark.parametrize("degree", [4, 20, 40])
def test_differentiation_is_exact_for_polynomials_up_to_the_degree(degree, alpha, beta):
    nodes = jgl_nodes(degree, alpha, beta)
    d = differentiation_matrix(nodes)
    for seed in range(3):
        poly = random_polynomial(degree, seed)
        exact = poly.deriv()(nodes)
        assert np.abs(d @ poly(nodes) - exact).max() <= 1e-12 * np.abs(exact).max() * degree


@pytest.mark.parametrize("degree", [6, 30])
def test_legendre_case_equals_the_textbook_lgl_matrix(degree):
    nodes = jgl_nodes(degree)
    p = special.eval_legendre(degree, nodes)
    with np.errstate(divide="ignore"):
        textbook = p[:, None] / (p[None, :] * (nodes[:, None] - nodes[None, :]))
    np.fill_diagonal(textbook, 0.0)
    textbook[0, 0] = -degree * (degree + 1) / 4.0
    textbook[-1, -1] = degree * (degree + 1) / 4.0
    np.testing.assert_allclose(differentiation_matrix(nodes), textbook, atol=1e-11)


@pytest.mark.parametrize("alpha,beta", PARAMETERS)
def test_closed_form_jacobi_differentiation_matrix(alpha, beta):
    """D_ij = w'(x_i) / (w'(x_j)(x_i - x_j)) with w = (1 - x^2) P_{N-1}^(a+1,b+1), plus the
    closed-form diagonal (an independent construction of the same matrix)."""
    degree = 24
    x = jgl_nodes(degree, alpha, beta)
    n, a, b = degree - 1, alpha + 1, beta + 1
    p = special.eval_jacobi(n, a, b, x)
    dp = 0.5 * (n + a + b + 1) * special.eval_jacobi(n - 1, a + 1, b + 1, x)
    w_prime = -2 * x * p + (1 - x**2) * dp
    with np.errstate(divide="ignore", invalid="ignore"):
        closed = w_prime[:, None] / (w_prime[None, :] * (x[:, None] - x[None, :]))
    interior = np.arange(1, degree)
    closed[interior, interior] = ((alpha + beta) * x[interior] + alpha - beta) / (
        2 * (1 - x[interior] ** 2)
    )
    closed[0, 0] = (alpha - degree * (degree + alpha + beta + 1)) / (2 * (beta + 2))
    closed[-1, -1] = (degree * (degree + alpha + beta + 1) - beta) / (2 * (alpha + 2))
    d = differentiation_matrix(x)
    np.testing.assert_allclose(d, closed, atol=1e-10 * np.abs(d).max())


@pytest.mark.parametrize("alpha,beta", PARAMETERS)
def test_quadrature_integrates_polynomials_up_to_the_degree_exactly(alpha, beta):
    degree = 30
    nodes = jgl_nodes(degree, alpha, beta)
    weights = quadrature_weights(nodes)
    for seed in range(3):
        poly = random_polynomial(degree, seed)
        exact = poly.integ()(1.0) - poly.integ()(-1.0)
        assert weights @ poly(nodes) == pytest.approx(exact, abs=1e-12)


def test_legendre_quadrature_weights_are_the_lgl_weights():
    degree = 20
    nodes = jgl_nodes(degree)
    lgl = 2.0 / (degree * (degree + 1) * special.eval_legendre(degree, nodes) ** 2)
    np.testing.assert_allclose(quadrature_weights(nodes), lgl, rtol=1e-12)


def test_barycentric_interpolation_reproduces_polynomials_anywhere():
    nodes = jgl_nodes(25, 0.94, 0.94)
    poly = random_polynomial(25)
    s = np.concatenate([np.linspace(-1, 1, 101), nodes[3:5]])
    np.testing.assert_allclose(interpolate(nodes, poly(nodes), s), poly(s), atol=1e-11)


@pytest.mark.parametrize(
    "degree,alpha,beta,match",
    [
        (1, 0, 0, "degree"),
        (2.5, 0, 0, "degree"),
        (10, -1, 0, "alpha"),
        (10, 0, -2, "beta"),
        (10, np.nan, 0, "alpha"),
    ],
)
def test_bad_discretisation_raises(degree, alpha, beta, match):
    with pytest.raises(ValueError, match=match):
        jgl_nodes(degree, alpha, beta)
