"""Compiled rigid-tether callbacks against the numpy reference of the same functions.

The kernels are a scalar rewrite of the reference, so on the same rows they agree to rounding
(1e-12 of each entry's scale); a batch equals its rows one by one bit for bit; complex input
(complex-step differentiation) and broadcasting input take the reference. The analytic Jacobian
is also checked against a complex-step derivative of the dynamics, an independent method.
Runs also under ``NUMBA_DISABLE_JIT=1``.
"""

import numpy as np
import pytest

from tether_env.physics import rigid_tether, rigid_tether_kernels

RTOL = 1e-12


def _rows(count, seed=0):
    """States around the paper's trajectories (Lambda in (0.05, 1.5)), tensions, costates."""
    rng = np.random.default_rng(seed)
    x = np.column_stack(
        [
            rng.uniform(-1.5, 1.5, count),
            rng.uniform(-1.0, 1.0, count),
            rng.uniform(0.05, 1.5, count),
            rng.uniform(-0.5, 0.5, count),
        ]
    )
    return x, rng.uniform(0.0, 4.0, (count, 1)), rng.normal(size=(count, 4))


def _close(ours, theirs):
    scale = np.max(np.abs(theirs), axis=-1, keepdims=True) + 1.0
    assert np.all(np.abs(ours - theirs) <= RTOL * scale)


def test_callbacks_agree_with_the_numpy_reference():
    x, u, lam = _rows(64)
    assert rigid_tether_kernels.real_rows(x, u, lam, columns=(4, 1, 4))  # the kernel path runs
    _close(rigid_tether.dynamics(x, u), rigid_tether._dynamics_numpy(x, u))
    for ours, theirs in zip(
        rigid_tether.jacobians(x, u), rigid_tether._jacobians_numpy(x, u), strict=True
    ):
        assert ours.shape == theirs.shape and ours.dtype == np.float64
        _close(ours, theirs)
    for ours, theirs in zip(
        rigid_tether.lagrangian_hessian(x, u, None, lam),
        rigid_tether._lagrangian_hessian_numpy(x, u, lam),
        strict=True,
    ):
        assert ours.shape == theirs.shape
        _close(ours, theirs)


def test_a_batch_equals_its_rows_bit_for_bit():
    x, u, lam = _rows(16, seed=1)
    whole = (
        rigid_tether.dynamics(x, u),
        *rigid_tether.jacobians(x, u),
        rigid_tether.lagrangian_hessian(x, u, None, lam)[0],
    )
    for i in range(len(x)):
        row = (
            rigid_tether.dynamics(x[i : i + 1], u[i : i + 1]),
            *rigid_tether.jacobians(x[i : i + 1], u[i : i + 1]),
            rigid_tether.lagrangian_hessian(x[i : i + 1], u[i : i + 1], None, lam[i : i + 1])[0],
        )
        for batch, single in zip(whole, row, strict=True):
            np.testing.assert_array_equal(batch[i : i + 1], single)


def test_complex_and_broadcast_input_take_the_reference():
    x, u, _ = _rows(8, seed=2)
    z = x + 1e-30j
    np.testing.assert_array_equal(rigid_tether.dynamics(z, u), rigid_tether._dynamics_numpy(z, u))
    assert rigid_tether.jacobians(z, u)[0].dtype == np.complex128
    one_tension = u[:1]  # (1, 1) broadcast over the rows: only the reference accepts it
    np.testing.assert_array_equal(
        rigid_tether.dynamics(x, one_tension), rigid_tether._dynamics_numpy(x, one_tension)
    )


@pytest.mark.parametrize("seed", [3, 4])
def test_kernel_jacobians_equal_complex_step_derivatives(seed):
    x, u, _ = _rows(10, seed=seed)
    a, b = rigid_tether.jacobians(x, u)
    step = 1e-30
    for j in range(4):
        bumped = x.astype(complex)
        bumped[:, j] += 1j * step
        np.testing.assert_allclose(
            a[:, :, j], rigid_tether.dynamics(bumped, u.astype(complex)).imag / step, rtol=1e-13
        )
    bumped_u = u + 1j * step
    np.testing.assert_allclose(
        b[:, :, 0], rigid_tether.dynamics(x.astype(complex), bumped_u).imag / step, atol=1e-15
    )
