"""Compiled square-root filter algebra against its numpy / LAPACK reference.

The references are LAPACK's QR (``_tria_rows_lapack``) and triangular solves (dpotrs), the numpy
sigma offsets, and the numpy rank-1 downdate of :mod:`controllers.filters.srukf`; each result is
also checked against what it must satisfy (L Lᵀ = AᵀA, the downdated product, P_zz Kᵀ = P_xzᵀ).
The QR is unique once the signs of the diagonal are fixed, so kernel and LAPACK agree to
rounding (1e-12 of the factor's size). Runs also under ``NUMBA_DISABLE_JIT=1``.
"""

import importlib

import numpy as np
import pytest
from scipy.linalg.lapack import dpotrs

from controllers.filters import kernels
from controllers.filters.srukf import _cholesky_downdate

sigma_points = importlib.import_module("controllers.filters.sigma_points")
RTOL = 1e-12


def _close(ours, theirs, rtol=RTOL):
    np.testing.assert_array_less(np.abs(ours - theirs), rtol * (np.max(np.abs(theirs)) + 1e-300))


@pytest.mark.parametrize("shape", [(25, 12), (12, 12), (5, 12), (41, 20), (3, 1)])
def test_tria_agrees_with_lapack_and_squares_back(shape):
    rows = np.random.default_rng(shape[0]).normal(size=shape)
    ours = kernels.tria_rows(rows)
    theirs = sigma_points._tria_rows_lapack(np.array(rows, order="F"))
    _close(ours, theirs)
    np.testing.assert_array_equal(ours, np.tril(ours))
    assert np.all(np.diagonal(ours) >= 0.0)
    _close(ours @ ours.T, rows.T @ rows, rtol=1e-13)
    np.testing.assert_array_equal(sigma_points.tria_rows(rows.copy()), ours)  # the public path


@pytest.mark.parametrize("first", [0, 1])
def test_weighted_tria_is_tria_of_the_weighted_rows(first):
    rng = np.random.default_rng(first)
    deviations, noise = rng.normal(size=(25, 12)), 0.1 * rng.normal(size=(12, 12))
    sqrt_w = np.sqrt(rng.uniform(0.1, 2.0, 25))
    rows = np.vstack([sqrt_w[first:, None] * deviations[first:], noise])
    _close(
        kernels.weighted_tria(sqrt_w, deviations, first, noise),
        sigma_points._tria_rows_lapack(np.array(rows, order="F")),
    )


def test_sigma_offsets_equal_the_numpy_ones():
    factor = np.tril(np.random.default_rng(2).normal(size=(7, 7)))
    ours = sigma_points.sigma_offsets(factor, 1.7)
    np.testing.assert_array_equal(ours, sigma_points._sigma_offsets_numpy(factor, 1.7))
    np.testing.assert_array_equal(ours[1:8], 1.7 * factor.T)


def test_downdate_agrees_with_the_reference_and_fails_alike():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(9, 9))
    factor = np.linalg.cholesky(a @ a.T + 9 * np.eye(9))
    v = 0.5 * factor[:, 0]
    ok, ours = kernels.cholesky_downdate(factor, v)
    assert ok
    _close(ours, _cholesky_downdate(factor, v))
    _close(ours, np.linalg.cholesky(factor @ factor.T - np.outer(v, v)), rtol=1e-11)
    assert not kernels.cholesky_downdate(factor, 10.0 * factor[:, 0])[0]
    assert _cholesky_downdate(factor, 10.0 * factor[:, 0]) is None


def test_gain_and_cross_covariance_agree_with_the_reference():
    rng = np.random.default_rng(4)
    weights = rng.uniform(-0.2, 1.0, 25)
    dx, dy = rng.normal(size=(25, 12)), rng.normal(size=(25, 7))
    p_xz = kernels.cross_covariance(weights, dx, dy)
    _close(p_xz, (weights[:, None] * dx).T @ dy)
    s_zz = np.linalg.cholesky(dy.T @ dy + np.eye(7))
    ok, gain_t = kernels.gain_transposed(s_zz, p_xz)
    reference, info = dpotrs(s_zz, p_xz.T, lower=1)
    assert ok and info == 0
    _close(gain_t, reference)
    _close(s_zz @ s_zz.T @ gain_t, p_xz.T, rtol=1e-12)
    singular = s_zz.copy()
    singular[3, 3] = 0.0
    assert not kernels.gain_transposed(singular, p_xz)[0]
    nan = s_zz.copy()
    nan[2, 2] = np.nan
    assert not kernels.gain_transposed(nan, p_xz)[0]
