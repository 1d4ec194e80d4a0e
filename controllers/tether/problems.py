"""Williams' tether problems on the rigid-rod prior model (eq. 28).

``stationkeeping_problem`` is the problem of Table 1 (eq. 29), ``retrieval_problem`` the
receding-horizon problem of Fig. 2 (eqs. 30-32).
"""

import numpy as np

from controllers.pseudospectral import OptimalControlProblem
from tether_env.physics import rigid_tether

__all__ = [
    "STATIONKEEPING_X0",
    "retrieval_oracle",
    "retrieval_problem",
    "task_problem",
    "rigid_dynamics_casadi",
    "stationkeeping_problem",
]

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


def retrieval_problem(
    horizon: float = 2.0,
    Q=None,
    R: float = 1.0,
    S_f=None,
    x_target=(0.0, 0.0, 0.05, 0.0),
    u_desired: float = 0.15,
) -> OptimalControlProblem:
    """The receding-horizon retrieval problem of Fig. 2 (eqs. 30-32) on the rigid-rod model:
    x_d = psi = x_f = (0, 0, 0.05, 0), u_d = 0.15, Q = I, R = 1, S_f = diag(1, 1, 10, 1),
    horizon T = 2."""
    return OptimalControlProblem(
        rigid_tether.dynamics,
        rigid_tether.N_STATES,
        rigid_tether.N_CONTROLS,
        horizon,
        np.eye(4) if Q is None else Q,
        R,
        terminal_weight=np.diag([1.0, 1.0, 10.0, 1.0]) if S_f is None else S_f,
        terminal_target=x_target,
        x_desired=x_target,
        u_desired=[u_desired],
        jacobians=rigid_tether.jacobians,
        lagrangian_hessian=rigid_tether.lagrangian_hessian,
    )


def task_problem(
    task, horizon: float = 2.0, *, tension_bounds: bool = True
) -> OptimalControlProblem:
    """:func:`retrieval_problem` on the objective of a tether environment ``task`` (its Q, R,
    S_f, x_f and u_d) over ``horizon``.

    ``tension_bounds`` (default True) bounds the planned tension by what the reel can apply,
    0 <= u <= u_max (a tether cannot push), so that the plan is the one the plant flies; False
    is the paper's problem, whose plan the environment clips after the fact."""
    problem = retrieval_problem(
        horizon=horizon,
        Q=task.Q,
        R=task.R,
        S_f=task.S_f,
        x_target=task.x_target,
        u_desired=task.u_desired,
    )
    return problem.with_control_bounds((0.0, task.u_max)) if tension_bounds else problem


def retrieval_oracle(
    task, x0, guess_times, guess_states, guess_controls, *, degree=160, tension_bounds=True
):
    """The open-loop optimum of a whole retrieval episode: the solver with the episode as its
    horizon, at high degree, on the task's objective (the best any policy can do on the rigid
    model with continuous control within the reel's tension bounds, or without them when
    ``tension_bounds`` is False: see :func:`task_problem`).

    Newton diverges over two orbits from a constant guess (the retrieval is open-loop
    unstable), so the guess is a trajectory, e.g. a closed-loop receding-horizon run:
    ``guess_times`` (K,), ``guess_states`` (K, 4) and ``guess_controls`` (K - 1,) or (K,),
    linearly interpolated at the nodes.
    """
    from controllers.pseudospectral import jgl_nodes, solve_ocp

    problem = task_problem(task, horizon=task.episode_time, tension_bounds=tension_bounds)
    times = np.asarray(guess_times, dtype=float)
    controls = np.asarray(guess_controls, dtype=float).reshape(-1)
    nodes_t = 0.5 * task.episode_time * (jgl_nodes(degree) + 1.0)
    x_guess = np.column_stack(
        [np.interp(nodes_t, times, np.asarray(guess_states)[:, i]) for i in range(4)]
    )
    u_guess = np.interp(nodes_t, times[: controls.size], controls)[:, None]
    return solve_ocp(problem, x0, degree=degree, guess=(x_guess, u_guess), max_iter=50)
