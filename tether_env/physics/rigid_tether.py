"""Rigid-rod tether model of Williams' eq. (28): in-plane libration and length under tension.

Nondimensional: time tau = omega t, length Lambda = l / L, control u = T / (m omega^2 L).
State x = (theta, theta', Lambda, Lambda'); primes are d/dtau.

    theta''  = -2 (theta' + 1) Lambda' / Lambda - 3 sin(theta) cos(theta)
    Lambda'' = Lambda [(theta' + 1)^2 + 3 cos^2(theta) - 1] - u

Every function takes a batch: x of shape (K, 4), u of shape (K, 1), and accepts complex input
(so that complex-step differentiation of the Jacobians is exact).
"""

import numpy as np

__all__ = ["N_STATES", "N_CONTROLS", "dynamics", "jacobians"]

N_STATES = 4
N_CONTROLS = 1


def dynamics(x, u, t=None):
    """Right-hand side f(x, u): arrays (K, 4), (K, 1) -> (K, 4). Time-invariant; t is ignored."""
    theta, rate, lam, lam_rate = x[:, 0], x[:, 1], x[:, 2], x[:, 3]
    s, c = np.sin(theta), np.cos(theta)
    orbit_rate = rate + 1.0
    xdot = np.empty(np.broadcast_shapes(x.shape, (1, 4)), dtype=np.result_type(x, u))
    xdot[:, 0] = rate
    xdot[:, 1] = -2.0 * orbit_rate * lam_rate / lam - 3.0 * s * c
    xdot[:, 2] = lam_rate
    xdot[:, 3] = lam * (orbit_rate**2 + 3.0 * c**2 - 1.0) - u[:, 0]
    return xdot


def jacobians(x, u, t=None):
    """Analytic (A, B) = (df/dx, df/du) of shapes (K, 4, 4) and (K, 4, 1)."""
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
