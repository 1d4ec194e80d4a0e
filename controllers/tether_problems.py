"""Williams' tether problems on the rigid-rod prior model (eq. 28).

``stationkeeping_problem`` is the problem of Table 1 (eq. 29); the retrieval problem of Fig. 2
(eqs. 30-32) lives with the receding-horizon policy.
"""

import numpy as np

from controllers.pseudospectral import OptimalControlProblem
from tether_env.physics import rigid_tether

__all__ = ["STATIONKEEPING_X0", "stationkeeping_problem", "rigid_dynamics_casadi"]

#: Initial state of Table 1: theta = -50 deg, Lambda = 0.3, at rest.
STATIONKEEPING_X0 = np.array([np.deg2rad(-50.0), 0.0, 0.3, 0.0])


def stationkeeping_problem() -> OptimalControlProblem:
    """Eq. (29): T = 6, Q = diag(10, 5, 10, 1), R = 1, u_d = 3, S_f = diag(20, 0, 100, 0),
    x_d = psi = (0, 0, 1, 0). (Eq. 29 writes the terminal term without the factor 1/2, so its
    weights are twice the printed coefficients.)"""
    return OptimalControlProblem(
        rigid_tether.dynamics,
        rigid_tether.N_STATES,
        rigid_tether.N_CONTROLS,
        6.0,
        np.diag([10.0, 5.0, 10.0, 1.0]),
        1.0,
        terminal_weight=np.diag([20.0, 0.0, 100.0, 0.0]),
        terminal_target=[0.0, 0.0, 1.0, 0.0],
        x_desired=[0.0, 0.0, 1.0, 0.0],
        u_desired=[3.0],
        jacobians=rigid_tether.jacobians,
        lagrangian_hessian=rigid_tether.lagrangian_hessian,
    )


def rigid_dynamics_casadi(x, u, t=None):
    """Eq. (28) on CasADi SX matrices (K, 4), (K, 1), for the direct-transcription peer."""
    import casadi as ca

    columns = rigid_tether.rates(x[:, 0], x[:, 1], x[:, 2], x[:, 3], u[:, 0], ca.sin, ca.cos)
    return ca.horzcat(*columns)
