"""Quasi-linearization and Newton's method on the pseudospectral collocation of the optimality
conditions (Williams, eqs. 10-27).

Every iteration linearises the dynamics about the current trajectory, collocates the state and
costate equations at the Jacobi-Gauss-Lobatto nodes, replaces the state rows at the first node by
the initial condition and the costate rows at the last node by the terminal condition, and solves
one linear system for all nodal states and costates. The control follows from the stationarity
condition node by node. The system is condensed before it is factored: states whose rate is
another state (x_p' = x_v, detected from the Jacobians) have x_v and lam_p eliminated exactly
(:mod:`controllers.pseudospectral.condense`; the full system is the fallback), and the LU factors
are reused across iterations and warm starts by iterative refinement (:mod:`.linear`).

``method="ql"`` is the paper's iteration: the costate equation keeps A^T lambda but drops the
curvature sum_i lambda_i Hess f_i, so it converges linearly. ``method="newton"`` keeps that term,
which makes the iteration Newton's method on the same collocation equations (quadratic
convergence; it also converges where the paper's iteration fails, e.g. Table 1 at N = 20).
"""

import cmath
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.polynomial import legendre

from controllers.pseudospectral import elimination, kernels
from controllers.pseudospectral.bounds import (
    MAX_ACTIVE_SET_RETURNS,
    ActiveSets,
    continuation_stages,
)
from controllers.pseudospectral.condense import CondensedCollocation, kinematic_pairs
from controllers.pseudospectral.inputs import check_inputs, initial_guess
from controllers.pseudospectral.linear import ReusedLUSolver, SingularMatrixError
from controllers.pseudospectral.nodes import (
    barycentric_weights,
    differentiation_matrix,
    jgl_nodes,
    quadrature_weights,
)
from controllers.pseudospectral.problem import (
    OptimalControlProblem,
)
from controllers.pseudospectral.result import STATUS_MESSAGES, OCPResult

__all__ = ["solve_ocp"]

# A converged step that is this much larger than the smallest one seen is diverging.
_DIVERGENCE_GROWTH = 1e6
_NO_CURVATURE = (np.zeros((0, 0, 0)),) * 3  # the paper's iteration drops the curvature term


@dataclass(frozen=True)
class _Grid:
    """Everything about the discretisation that does not depend on the iterate."""

    nodes: np.ndarray
    diff: np.ndarray  # (2 / T) D
    weights: np.ndarray  # (T / 2) * integrals of the Lagrange basis
    to_legendre: np.ndarray  # nodal values -> Legendre coefficients
    barycentric: np.ndarray


@lru_cache(maxsize=32)
def _grid(degree, alpha, beta, horizon):
    nodes = jgl_nodes(degree, alpha, beta)
    diff = differentiation_matrix(nodes) * (2.0 / horizon)
    weights = quadrature_weights(nodes) * (horizon / 2.0)
    try:
        to_legendre = np.linalg.inv(legendre.legvander(nodes, degree))
    except np.linalg.LinAlgError:
        raise ValueError(
            f"alpha = {alpha!r}, beta = {beta!r} cluster the nodes so closely at degree {degree} "
            "that they do not determine a polynomial; use moderate Jacobi parameters"
        ) from None
    return _Grid(nodes, diff, weights, to_legendre, barycentric_weights(nodes))


@lru_cache(maxsize=32)
def _condensed(degree, alpha, beta, horizon, n, pairs):
    return CondensedCollocation(_grid(degree, alpha, beta, horizon).diff, n, pairs)


def _running_weight(q, cross, r):
    """[[Q^T, N], [N^T, R^T]], so that r_x = dx Q^T + du N^T and r_u = dx N + du R^T are one
    product (``np.block`` of the same blocks, without its generality's cost)."""
    n, m = cross.shape
    weight = np.empty((n + m, n + m))
    weight[:n, :n] = q.T
    weight[:n, n:] = cross
    weight[n:, :n] = cross.T
    weight[n:, n:] = r.T
    return weight


def _running_cost(deviation, running_weight):
    """1/2 [dx; du]^T [[Q, N], [N^T, R]] [dx; du] row by row; ``deviation`` is [dx, du]."""
    return 0.5 * np.einsum("ki,ki->k", deviation @ running_weight, deviation)


def _terminal_cost(problem, x_final):
    miss = problem.terminal_map @ x_final - problem.terminal_target
    return 0.5 * miss @ problem.terminal_weight @ miss


def _all_finite(values) -> bool:
    """Whether every entry is finite: a sum is not when an entry is not (NaN and inf
    propagate); the elementwise test only tells an overflowing sum from a non-finite entry."""
    values = np.asarray(values)
    return cmath.isfinite(values.sum()) or bool(np.isfinite(values).all())  # real or complex


def _all_float64(*arrays):
    """Whether the kernels take these callback outputs (float64 arrays; else the reference)."""
    return all(isinstance(v, np.ndarray) and v.dtype == np.float64 for v in arrays)


def _tail_ratio(grid, values):
    coefficients = np.abs(grid.to_legendre @ values)
    head = np.maximum(coefficients.max(axis=0), np.finfo(float).tiny)
    return float((coefficients[-3:].max(axis=0) / head).max())


# The continuation's stages: the bounds widened by these fractions of the amount by which the
# unbounded solution exceeds them, then the bounds themselves.
def solve_ocp(
    problem: OptimalControlProblem,
    x0,
    t0: float = 0.0,
    *,
    degree: int = 30,
    alpha: float = 0.0,
    beta: float = 0.0,
    method: str = "newton",
    guess=None,
    tol: float = 1e-7,
    max_iter: int = 100,
    terminal_costate: str = "exact",
    max_tail_ratio: float = 0.25,
    use_kernels: bool = True,
    bounds_continuation: bool = True,
) -> OCPResult:
    """Solve an optimal control problem on [t0, t0 + T] by pseudospectral collocation.

    Parameters
    ----------
    problem : OptimalControlProblem
    x0 : array_like (n,)
        State at t0.
    t0 : float
        Start of the horizon.
    degree : int
        N, the polynomial degree (N + 1 nodes), >= 2.
    alpha, beta : float
        Jacobi parameters (> -1) of the Gauss-Lobatto nodes; 0, 0 gives Legendre nodes.
    method : {"newton", "ql"}
        "ql" is the paper's quasi-linearization (eqs. 16-27); "newton" adds the curvature of
        the dynamics to the costate equation (Newton's method on the same equations).
    guess : None, OCPResult or tuple
        Initial trajectory: None takes x_desired, u_desired (and zero costates); an OCPResult is
        interpolated at the new nodes (the receding-horizon warm start); a tuple (x, u[, lam])
        gives nodal values or constants broadcast to them.
    tol : float
        Convergence when the L2 norm of the change of all nodal states is below tol.
    max_iter : int
        Iteration limit.
    terminal_costate : {"exact", "paper"}
        "exact" imposes lambda(t+T) = M_f^T S_f (M_f x - psi). "paper" imposes half of it, the
        convention that reproduces Williams' Table 1 (J is still evaluated with the full
        terminal cost).
    max_tail_ratio : float
        A converged solution is rejected as unresolved (status 4) when, for some state or
        control, the largest of its three highest Legendre coefficients exceeds this fraction of
        its largest coefficient. A polynomial that resolves a smooth trajectory has a tail
        orders of magnitude smaller; the paper's iteration at N = 20 settles on an aliased,
        oscillating fixed point whose tail is as large as its head.
    use_kernels : bool
        Run each iteration's node-local elimination, condensed assembly and back-substitution
        as compiled kernels (:mod:`controllers.pseudospectral.kernels`) when the callbacks
        return float64 arrays (default); False runs the numpy reference. The setting also
        selects the linear solver's refinement (compiled or LAPACK / numpy) of a cold solve;
        a warm start keeps the linear solver of its guess, and with it that choice.
    bounds_continuation : bool
        With control bounds and a guess that is not an OCPResult: first solve without the
        bounds, then close them in stages (:data:`_CONTINUATION`), each bounded (semismooth
        Newton) iteration warm-started from the previous stage, projected onto its box
        (default). A stage that fails hands over to the problem's bounds from the last stage
        that converged; an unbounded phase that fails, to the bounded iteration from the guess.
        The iterations of all stages count towards ``max_iter``. False, and a warm start from
        an OCPResult, run the bounded iteration from the guess.

    Returns
    -------
    OCPResult
        A failed solve is a result, not an exception: ``success`` False with ``status`` and
        ``message`` (:data:`STATUS_MESSAGES`), e.g. status 2 when the dynamics return NaN.

    Raises
    ------
    TypeError, ValueError
        Invalid arguments, as scipy does: a non-numeric or non-finite x0, t0 or guess, a
        guess of the wrong shape or from another problem, a bad option; and, on the first
        iteration of a problem's first solve, callbacks whose outputs have the wrong shape or
        dtype (see :class:`OptimalControlProblem`). The message names the argument and says
        what was expected and what came.
    """
    options = dict(
        degree=degree,
        alpha=alpha,
        beta=beta,
        method=method,
        tol=tol,
        max_iter=max_iter,
        terminal_costate=terminal_costate,
        max_tail_ratio=max_tail_ratio,
    )
    x0, t0 = check_inputs(problem, x0, t0, options)
    if not isinstance(bounds_continuation, bool | np.bool_):
        raise TypeError(f"bounds_continuation must be a bool, got {bounds_continuation!r}")
    n, horizon = problem.n_states, problem.horizon
    key = (int(degree), float(alpha), float(beta), horizon)
    grid = _grid(*key)
    t = t0 + 0.5 * horizon * (grid.nodes + 1.0)
    references = problem.check_outputs("references", None, None, t)
    x_desired, u_desired = (np.asarray(v, dtype=float) for v in references)
    x, u, lam = initial_guess(problem, guess, t, x_desired, u_desired)
    # A warm start also reuses the previous solve's LU factors (as a preconditioner only).
    linear_solver = (
        guess.linear_solver
        if isinstance(guess, OCPResult)
        else ReusedLUSolver(use_kernels=use_kernels)
    )

    q, cross, r = problem.Q, problem.cross_weight, problem.R
    running_weight = _running_weight(q, cross, r)
    terminal_scale = 0.5 if terminal_costate == "paper" else 1.0
    terminal_block = terminal_scale * (
        problem.terminal_map.T @ problem.terminal_weight @ problem.terminal_map
    )
    terminal_rhs = -terminal_scale * (
        problem.terminal_map.T @ problem.terminal_weight @ problem.terminal_target
    )
    problem_bounds = problem.control_bounds
    phases = [problem_bounds]
    if problem_bounds is not None:
        # The dynamics are linearised about controls inside the box (the model may be
        # undefined outside it).
        u = np.clip(u, *problem_bounds)
        if bounds_continuation and not isinstance(guess, OCPResult):
            phases = [None]
    start = (x, u, lam)
    active = None
    system = None
    step_norms = []
    status = 1
    iterations = 0
    while phases:
        bounds = phases.pop(0)
        # Each stage is its own semismooth Newton iteration.
        active_sets = None if bounds is None else ActiveSets()
        status = 1
        while iterations < max_iter:
            iterations += 1
            # The callbacks' outputs are checked on the first iteration of the problem's first
            # solve (shape and dtype); after that these are plain calls.
            f = problem.check_outputs("dynamics", x, u, t)
            if not _all_finite(f):
                status = 2
                break
            a, b = problem.check_outputs("jacobians", x, u, t)
            if system is None or not system.layout.holds(a, b):
                layout = _condensed(*key, n, kinematic_pairs(a, b))
                system = layout.bind(terminal_block, terminal_rhs, x0, use_kernels=use_kernels)
            curvature = _NO_CURVATURE
            if method == "newton":
                curvature = problem.check_outputs("lagrangian_hessian", x, u, t, lam)
            # The control eliminated node by node (A~, W, G^ and the right-hand sides), compiled
            # for float64 callbacks; the same functions in numpy otherwise.
            terms = kernels if use_kernels and _all_float64(f, a, b, *curvature) else elimination
            if bounds is None:
                ok, a_tilde, coupling, g_hat, rhs_x, rhs_lam, solved = terms.stationarity_terms(
                    f, a, b, x, u, x_desired, u_desired, running_weight, q, cross, r, *curvature
                )
            else:
                ok, a_tilde, coupling, g_hat, rhs_x, rhs_lam, solved, active = (
                    terms.box_stationarity_terms(
                        f, a, b, x, u, lam, x_desired, u_desired, running_weight, q, cross, r,
                        *curvature, *bounds,
                    )
                )  # fmt: skip
            if not ok:
                status = 6
                break
            try:
                x_new, lam_new = system.solve(
                    linear_solver, a_tilde, coupling, g_hat, rhs_x, rhs_lam
                )
            except SingularMatrixError:
                status = 5
                break
            u_new, step, finite = terms.control_update(u, solved, lam_new, x_new, x)
            if not finite:
                status = 2
                break
            step_norms.append(step)
            x, u, lam = x_new, u_new, lam_new
            if bounds is not None:
                # Exactly on the bounds (u + (bound - u) is the bound only up to rounding).
                u = np.where(active > 0, bounds[1], np.where(active < 0, bounds[0], u))
                changed = active_sets.record(active, step)
                if active_sets.returns >= MAX_ACTIVE_SET_RETURNS:
                    status = 7
                    break
                if step < tol and not changed:
                    status = 0
                    break
                if step > _DIVERGENCE_GROWTH * max(active_sets.smallest_step, tol):
                    status = 3
                    break
                continue
            if step < tol:
                status = 0
                break
            if step > _DIVERGENCE_GROWTH * max(min(step_norms), tol):
                status = 3
                break
        if bounds is None and problem_bounds is not None:
            # The unbounded first phase of a continuation: from its solution the bounds close
            # in stages; when it failed, the bounded iteration starts from the guess.
            phases = continuation_stages(u, problem_bounds) if status == 0 else [problem_bounds]
            if status == 0:
                start = (x, np.clip(u, *phases[0]), lam)
            x, u, lam = start
        elif phases and status != 0:
            # A stage that failed: the problem's own bounds from the last stage that converged.
            phases = phases[-1:]
            x, u, lam = start[0], np.clip(start[1], *problem_bounds), start[2]
        elif phases:
            start = (x, np.clip(u, *phases[0]), lam)
    if problem_bounds is not None:
        u = np.clip(u, *problem_bounds)  # free components end inside the box up to the tol
        if status == 1 and active_sets.returns:
            status = 7

    cost = float(
        grid.weights
        @ _running_cost(np.concatenate([x - x_desired, u - u_desired], axis=1), running_weight)
        + _terminal_cost(problem, x[-1])
    )
    result = OCPResult(
        t=t,
        x=x,
        u=u,
        lam=lam,
        cost=cost,
        iterations=iterations,
        step_norms=np.array(step_norms),
        success=status == 0,
        status=status,
        message=STATUS_MESSAGES[status],
        nodes=grid.nodes,
        linear_solver=linear_solver,
        _barycentric=grid.barycentric,
    )
    if problem_bounds is not None:
        result.control_bounds = problem_bounds
        result.active = None if active is None else active != 0
    if status == 0:
        result.tail_ratio = _tail_ratio(grid, np.concatenate([x, u], axis=1))
        if result.tail_ratio > max_tail_ratio:
            result.status, result.success = 4, False
            result.message = f"{STATUS_MESSAGES[4]} (tail ratio {result.tail_ratio:.3g})"
    return result
