"""A direct Legendre-Gauss-Lobatto transcription solved by CasADi + IPOPT.

The modern stand-in for the NPSOL column of Williams' Table 1: the standard Legendre
pseudospectral method (Fahroo and Ross), which collocates the dynamics at all N + 1 LGL nodes,
imposes x(t0) = x0 as a constraint and integrates the cost with the LGL weights; the problem's
control bounds, if any, are simple bounds on the nodal controls. CasADi is an
optional dependency (``pip install tether-rhc[peers]``), imported when a solve is requested.
"""

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from controllers.pseudospectral import (
    OptimalControlProblem,
    differentiation_matrix,
    jgl_nodes,
    quadrature_weights,
)

__all__ = ["DirectResult", "solve_lgl_ipopt"]


@dataclass
class DirectResult:
    """Outcome of :func:`solve_lgl_ipopt`; ``build_seconds`` is the CasADi graph and solver
    construction, ``solve_seconds`` the IPOPT call alone."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    cost: float
    success: bool
    status: str
    build_seconds: float
    solve_seconds: float
    iterations: int


def solve_lgl_ipopt(
    problem: OptimalControlProblem,
    symbolic_dynamics: Callable,
    x0,
    degree: int,
    *,
    t0: float = 0.0,
    tol: float = 1e-10,
) -> DirectResult:
    """Solve ``problem`` by direct LGL collocation with IPOPT.

    Parameters
    ----------
    problem : OptimalControlProblem
        Supplies weights, references, horizon and control bounds (its numpy dynamics are not
        used).
    symbolic_dynamics : callable
        ``symbolic_dynamics(X, U, t)`` on CasADi SX matrices X (K, n), U (K, m) and the numeric
        node times t (K,), returning an SX (K, n): the same dynamics written for CasADi.
    x0 : array_like (n,)
    degree : int
        N (N + 1 Legendre-Gauss-Lobatto nodes).
    tol : float
        IPOPT's convergence tolerance.
    """
    import casadi as ca

    start = time.perf_counter()
    n, m, horizon = problem.n_states, problem.n_controls, problem.horizon
    nodes = jgl_nodes(degree)
    t = t0 + 0.5 * horizon * (nodes + 1.0)
    diff = differentiation_matrix(nodes) * (2.0 / horizon)
    weights = quadrature_weights(nodes) * (0.5 * horizon)
    x_sym = ca.SX.sym("x", degree + 1, n)
    u_sym = ca.SX.sym("u", degree + 1, m)
    dx = x_sym - ca.DM(problem.x_desired(t))
    du = u_sym - ca.DM(problem.u_desired(t))
    running = (
        ca.sum2(ca.mtimes(dx, ca.DM(problem.Q)) * dx)
        + 2.0 * ca.sum2(ca.mtimes(dx, ca.DM(problem.cross_weight)) * du)
        + ca.sum2(ca.mtimes(du, ca.DM(problem.R)) * du)
    )
    miss = ca.mtimes(ca.DM(problem.terminal_map), x_sym[degree, :].T) - ca.DM(
        problem.terminal_target
    )
    cost = 0.5 * ca.mtimes(ca.DM(weights).T, running) + 0.5 * ca.mtimes(
        [miss.T, ca.DM(problem.terminal_weight), miss]
    )
    defects = ca.mtimes(ca.DM(diff), x_sym) - symbolic_dynamics(x_sym, u_sym, t)
    constraints = ca.vertcat(ca.vec(defects), (x_sym[0, :] - ca.DM(np.asarray(x0)).T).T)
    variables = ca.vertcat(ca.vec(x_sym), ca.vec(u_sym))
    solver = ca.nlpsol(
        "lgl",
        "ipopt",
        {"x": variables, "f": cost, "g": constraints},
        {"ipopt.print_level": 0, "print_time": 0, "ipopt.tol": tol, "ipopt.sb": "yes"},
    )
    built = time.perf_counter()
    k = degree + 1
    u_guess = np.asarray(problem.u_desired(t), dtype=float)
    lower = np.full(n * k + m * k, -np.inf)
    upper = np.full(n * k + m * k, np.inf)
    if problem.control_bounds is not None:
        low, high = problem.control_bounds
        u_guess = np.clip(u_guess, low, high)
        lower[n * k :] = np.repeat(low, k)  # u is stacked component by component
        upper[n * k :] = np.repeat(high, k)
    guess = np.concatenate(
        [np.asarray(problem.x_desired(t)).ravel(order="F"), u_guess.ravel(order="F")]
    )
    solution = solver(x0=guess, lbg=0.0, ubg=0.0, lbx=lower, ubx=upper)
    solved = time.perf_counter()
    stats = solver.stats()
    z = np.asarray(solution["x"]).ravel()
    return DirectResult(
        t=t,
        x=z[: n * k].reshape(n, k).T,
        u=z[n * k :].reshape(m, k).T,
        cost=float(solution["f"]),
        success=bool(stats["success"]),
        status=str(stats["return_status"]),
        build_seconds=built - start,
        solve_seconds=solved - built,
        iterations=int(stats["iter_count"]),
    )
