"""Rigid-rod tether model of Williams' eq. (28): in-plane libration and length under tension.

Nondimensional: time tau = omega t, length Lambda = l / L, control u = T / (m omega^2 L).
State x = (theta, theta', Lambda, Lambda'); primes are d/dtau.

    theta''  = -2 (theta' + 1) Lambda' / Lambda - 3 sin(theta) cos(theta)
    Lambda'' = Lambda [(theta' + 1)^2 + 3 cos^2(theta) - 1] - u

``dynamics`` and ``jacobians`` take a batch: x of shape (K, 4), u of shape (K, 1), and accept
complex input (so that complex-step differentiation of the Jacobians is exact). Real float64
batches run compiled kernels (:mod:`tether_env.physics.rigid_tether_kernels`, numba); any other
input runs the numpy reference (``_dynamics_numpy`` and its siblings), which the kernels
reproduce to rounding.
:func:`rk4_sample` propagates the state over one sample of constant tension by fixed-step RK4,
integrating a running cost together with the state; it works component-wise on plain floats
(fast for one plant) or on arrays of shape (K,) (a batch of plants), and is what the
environments use.
"""

import math
from collections.abc import Callable

import numpy as np

from tether_env.physics import rigid_tether_kernels as kernels

__all__ = [
    "N_STATES",
    "N_CONTROLS",
    "dynamics",
    "jacobians",
    "lagrangian_hessian",
    "rates",
    "retrieval_feedback",
    "rk4_sample",
]

N_STATES = 4
N_CONTROLS = 1


def dynamics(x, u, t=None):
    """Right-hand side f(x, u): arrays (K, 4), (K, 1) -> (K, 4). Time-invariant; t is ignored."""
    if kernels.real_rows(x, u, columns=(4, 1)):
        xdot = np.empty((x.shape[0], 4))
        kernels.dynamics_rows(x, u, xdot)
        return xdot
    return _dynamics_numpy(x, u)


def _dynamics_numpy(x, u):
    """The numpy reference of :func:`dynamics` (any dtype, broadcasting rows)."""
    xdot = np.empty(np.broadcast_shapes(x.shape, (1, 4)), dtype=np.result_type(x, u))
    xdot[:, 0], xdot[:, 1], xdot[:, 2], xdot[:, 3] = rates(
        x[:, 0], x[:, 1], x[:, 2], x[:, 3], u[:, 0], np.sin, np.cos
    )
    return xdot


def rates(theta, rate, lam, lam_rate, u, sin=math.sin, cos=math.cos):
    """Eq. (28) component-wise: the derivatives of (theta, theta', Lambda, Lambda').

    Each argument is a float or an array (all broadcastable); ``sin`` and ``cos`` are the
    functions for that type (``math``'s for floats, which is ~10x faster than numpy's on a
    scalar; ``np.sin``/``np.cos`` for arrays or complex input).
    """
    s, c = sin(theta), cos(theta)
    orbit_rate = rate + 1.0
    return (
        rate,
        -2.0 * orbit_rate * lam_rate / lam - 3.0 * s * c,
        lam_rate,
        lam * (orbit_rate * orbit_rate + 3.0 * c * c - 1.0) - u,
    )


def jacobians(x, u, t=None):
    """Analytic (A, B) = (df/dx, df/du) of shapes (K, 4, 4) and (K, 4, 1)."""
    if kernels.real_rows(x, u, columns=(4, 1)):
        a, b = np.zeros((x.shape[0], 4, 4)), np.zeros((x.shape[0], 4, 1))
        kernels.jacobian_rows(x, a, b)
        return a, b
    return _jacobians_numpy(x, u)


def _jacobians_numpy(x, u):
    """The numpy reference of :func:`jacobians`."""
    theta, rate, lam, lam_rate = x[:, 0], x[:, 1], x[:, 2], x[:, 3]
    s, c = np.sin(theta), np.cos(theta)
    orbit_rate = rate + 1.0
    k = x.shape[0]
    a = np.zeros((k, 4, 4), dtype=np.result_type(x, u))
    a[:, 0, 1] = 1.0
    a[:, 1, 0] = -3.0 * (c**2 - s**2)
    a[:, 1, 1] = -2.0 * lam_rate / lam
    a[:, 1, 2] = 2.0 * orbit_rate * lam_rate / lam**2
    a[:, 1, 3] = -2.0 * orbit_rate / lam
    a[:, 2, 3] = 1.0
    a[:, 3, 0] = -6.0 * lam * s * c
    a[:, 3, 1] = 2.0 * lam * orbit_rate
    a[:, 3, 2] = orbit_rate**2 + 3.0 * c**2 - 1.0
    b = np.zeros((k, 4, 1), dtype=a.dtype)
    b[:, 3, 0] = -1.0
    return a, b


def lagrangian_hessian(x, u, t, lam):
    """Blocks (H_xx, H_xu, H_uu) of sum_i lam_i Hess f_i for Newton's method, analytic.

    Only theta'' and Lambda'' are nonlinear, and u enters linearly, so H_xu = H_uu = 0.
    """
    if kernels.real_rows(x, u, lam, columns=(4, 1, 4)):
        k = x.shape[0]
        h = np.zeros((k, 4, 4))
        kernels.lagrangian_hessian_rows(x, lam, h)
        return h, np.zeros((k, 4, 1)), np.zeros((k, 1, 1))
    return _lagrangian_hessian_numpy(x, u, lam)


def _lagrangian_hessian_numpy(x, u, lam):
    """The numpy reference of :func:`lagrangian_hessian`."""
    theta, rate, lam_len, lam_rate = x[:, 0], x[:, 1], x[:, 2], x[:, 3]
    mu_rate, mu_len_rate = lam[:, 1], lam[:, 3]
    s2, c2 = np.sin(2.0 * theta), np.cos(2.0 * theta)
    orbit_rate = rate + 1.0
    k = x.shape[0]
    h = np.zeros((k, 4, 4), dtype=np.result_type(x, lam))
    inverse = 1.0 / lam_len
    # theta'' = -2 (theta'+1) Lambda'/Lambda - (3/2) sin 2theta, and
    # Lambda'' = Lambda [(theta'+1)^2 + 3 cos^2 theta - 1] - u; the Hessian is symmetric, so each
    # mixed entry is written to both of its places.
    h[:, 0, 0] = 6.0 * (mu_rate * s2 - mu_len_rate * lam_len * c2)
    h[:, 0, 2] = h[:, 2, 0] = -3.0 * mu_len_rate * s2
    h[:, 1, 1] = 2.0 * mu_len_rate * lam_len
    h[:, 1, 2] = h[:, 2, 1] = 2.0 * (
        mu_rate * lam_rate * inverse * inverse + mu_len_rate * orbit_rate
    )
    h[:, 1, 3] = h[:, 3, 1] = -2.0 * mu_rate * inverse
    h[:, 2, 2] = -4.0 * mu_rate * orbit_rate * lam_rate * inverse**3
    h[:, 2, 3] = h[:, 3, 2] = 2.0 * mu_rate * orbit_rate * inverse * inverse
    return h, np.zeros((k, 4, 1), dtype=h.dtype), np.zeros((k, 1, 1), dtype=h.dtype)


def rk4_sample(
    x: tuple,
    u,
    dt: float,
    substeps: int = 1,
    state_cost: Callable | None = None,
    sin: Callable = math.sin,
    cos: Callable = math.cos,
):
    """Propagate eq. (28) over ``dt`` at constant tension ``u`` by ``substeps`` RK4 steps.

    Parameters
    ----------
    x : tuple of 4 floats or 4 arrays of shape (K,)
        (theta, theta', Lambda, Lambda') at the start of the sample.
    u : float or array of shape (K,)
        Nondimensional tension, held over the sample.
    dt : float
        Sample length (nondimensional time).
    substeps : int
        Number of equal RK4 steps.
    state_cost : callable or None
        ``state_cost(theta, rate, lam, lam_rate)`` -> running cost density of the state; its
        integral over the sample is computed by the same RK4 stages (exactly RK4 applied to the
        state augmented with the cost integral), so it is as accurate as the state.
    sin, cos : callable
        Trigonometric functions for the component type (see :func:`rates`).

    Returns
    -------
    x_next : tuple
        The state at the end of the sample, same types as ``x``.
    cost : float or array of shape (K,)
        Integral of ``state_cost`` over the sample (0.0 when ``state_cost`` is None).
    """
    h = dt / substeps
    half = 0.5 * h
    sixth = h / 6.0
    th, w, lam, lr = x
    cost = 0.0
    for _ in range(substeps):
        a0, a1, a2, a3 = rates(th, w, lam, lr, u, sin, cos)
        s1 = (th + half * a0, w + half * a1, lam + half * a2, lr + half * a3)
        b0, b1, b2, b3 = rates(*s1, u, sin, cos)
        s2 = (th + half * b0, w + half * b1, lam + half * b2, lr + half * b3)
        c0, c1, c2, c3 = rates(*s2, u, sin, cos)
        s3 = (th + h * c0, w + h * c1, lam + h * c2, lr + h * c3)
        d0, d1, d2, d3 = rates(*s3, u, sin, cos)
        if state_cost is not None:
            cost = cost + sixth * (
                state_cost(th, w, lam, lr)
                + 2.0 * (state_cost(*s1) + state_cost(*s2))
                + state_cost(*s3)
            )
        th = th + sixth * (a0 + 2.0 * (b0 + c0) + d0)
        w = w + sixth * (a1 + 2.0 * (b1 + c1) + d1)
        lam = lam + sixth * (a2 + 2.0 * (b2 + c2) + d2)
        lr = lr + sixth * (a3 + 2.0 * (b3 + c3) + d3)
    return (th, w, lam, lr), cost


def retrieval_feedback(
    theta,
    rate,
    lam,
    lam_rate,
    lam_final: float = 0.05,
    bandwidth: float = 0.6,
    libration_gain: float = 2.0,
    cos: Callable = math.cos,
):
    """A stabilising retrieval law: tension that feedback-linearises eq. (28)'s radial equation.

    It imposes Lambda'' = -2 w Lambda' - w^2 (Lambda - Lambda_f) + k Lambda theta' (critically
    damped approach to Lambda_f at bandwidth w; the theta' term slows the reel while the tether
    swings forward, which damps the libration that retrieval pumps). With the defaults it
    retrieves the paper's task (1 -> 0.05 in two orbits) with peak theta ~15 deg and u in
    [0.13, 3.35]. Components are floats or arrays (pass ``cos=np.cos`` for arrays). A baseline
    for tests and benchmarks, not the project's controller.
    """
    wanted = (
        -2.0 * bandwidth * lam_rate - bandwidth**2 * (lam - lam_final) + libration_gain * lam * rate
    )
    orbit_rate = rate + 1.0
    c = cos(theta)
    return lam * (orbit_rate * orbit_rate + 3.0 * c * c - 1.0) - wanted
