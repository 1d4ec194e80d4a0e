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
import math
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
from controllers.pseudospectral.globalisation import (
    MIN_STEP_LENGTH,
    ControlDamping,
    collocation_residual,
    hessian_shift,
    shorter_step,
    sufficient_decrease,
)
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


def _shifted_control_hessian(r, curvature, m):
    """The curvature blocks with G_uu = r + h_uu shifted to positive definite at the nodes
    where it is not (:func:`hessian_shift`), and the number of those nodes."""
    h_xx, h_xu, h_uu = curvature
    if not len(h_uu):  # a constant G_uu = R, positive definite by validation
        return curvature, 0
    shift = hessian_shift(r + h_uu)
    shifted = int(np.count_nonzero(shift))
    if not (shifted and np.isfinite(shift).all()):
        return curvature, 0
    return (h_xx, h_xu, h_uu + shift[:, None, None] * np.eye(m)), shifted


def _eliminate(terms, bounds, f, a, b, x, u, lam, weights, curvature):
    """One iteration's node-local elimination (:mod:`.elimination`): ``(ok, a_tilde, w, g_hat,
    rhs_x, rhs_lam, solved, active)``, ``active`` None without bounds."""
    if bounds is None:
        return (*terms.stationarity_terms(f, a, b, x, u, *weights, *curvature), None)
    return terms.box_stationarity_terms(f, a, b, x, u, lam, *weights, *curvature, *bounds)


def _tail_ratio(grid, values):
    coefficients = np.abs(grid.to_legendre @ values)
    head = np.maximum(coefficients.max(axis=0), np.finfo(float).tiny)
    return float((coefficients[-3:].max(axis=0) / head).max())


class _Iterate:
    """What an iteration needs of the callbacks at its iterate (x, u): the dynamics, their
    Jacobians (None when the dynamics are not finite) and the general cost's derivatives."""

    __slots__ = ("f", "a", "b", "costs")

    def __init__(self, problem, x, u, t):
        self.f = problem.check_outputs("dynamics", x, u, t)
        self.a = self.b = self.costs = None
        if _all_finite(self.f):
            self.a, self.b = problem.check_outputs("jacobians", x, u, t)
            general = problem.general_cost
            self.costs = None if general is None else general.running_at(x, u, t)

    @property
    def finite(self) -> bool:
        return self.a is not None


class _Anchor:
    """The line search's last accepted iterate: its (x, u, lam) and callbacks' values, the full
    Newton point from it, the norm of that step, its index among the iterations, the active
    set it had (bytes, or None without bounds) with the diagonal of its G_uu, and the fraction
    of the step taken. ``residual`` is its collocation residual, computed when first needed."""

    __slots__ = (
        "start", "iterate", "full", "step", "index", "active", "diagonal", "length", "residual"
    )  # fmt: skip

    def __init__(self, start, iterate, full, step, index, active, diagonal):
        self.start, self.iterate, self.full, self.step = start, iterate, full, step
        self.index, self.active, self.diagonal = index, active, diagonal
        self.length = 1.0
        self.residual = None

    def point(self):
        """The iterate a step of ``length`` from the start reaches."""
        return tuple(
            old + self.length * (new - old) for old, new in zip(self.start, self.full, strict=True)
        )


def _cost_gradient(iterate, x, u, references, running_weight):
    """The running cost's gradient (r_x, r_u) at every node: the quadratic part plus L_x, L_u."""
    n = x.shape[1]
    gradient = np.concatenate([x - references[0], u - references[1]], axis=1) @ running_weight
    r_x, r_u = gradient[:, :n], gradient[:, n:]
    if iterate.costs is not None:
        r_x, r_u = r_x + iterate.costs.gradient[0], r_u + iterate.costs.gradient[1]
    return r_x, r_u


def _residual(grid, x0, problem, iterate, point, references, running_weight, terminal, bounds,
              diagonal):  # fmt: skip
    """:func:`collocation_residual` at ``point`` = (x, u, lam), ``iterate`` its callbacks'
    values; inf where they are not finite."""
    if not iterate.finite:
        return math.inf
    x, u, lam = point
    r_x, r_u = _cost_gradient(iterate, x, u, references, running_weight)
    terminal_residual = lam[-1] - terminal[0] @ x[-1] - terminal[1]
    general = problem.general_cost
    if general is not None and general.terminal_cost is not None:
        terminal_residual = terminal_residual - general.terminal_at(x[-1], hessian=False)[0]
    projection = None if bounds is None else (*bounds, diagonal)
    return collocation_residual(
        grid.diff, x0, x, u, lam, iterate.f, iterate.a, iterate.b, r_x, r_u, terminal_residual,
        projection,
    )  # fmt: skip


def _general_elimination_inputs(problem, iterate, x, u, references, running_weight, curvature):
    """The elimination's inputs for a problem with general costs: the quadratic path's
    functions with weight = I and "references" x - r_x, u - r_u (so that their gradient is the
    total r_x, r_u), zero quadratic blocks and the total Hessians (cost + curvature) per node."""
    n, m = problem.n_states, problem.n_controls
    r_x, r_u = _cost_gradient(iterate, x, u, references, running_weight)
    l_xx, l_xu, l_uu = iterate.costs.hessians
    hessians = [problem.Q + l_xx, problem.cross_weight + l_xu, problem.R + l_uu]
    if curvature[0].shape[0]:
        hessians = [h + c for h, c in zip(hessians, curvature, strict=True)]
    weights = (np.eye(n + m), np.zeros((n, n)), np.zeros((n, m)), np.zeros((m, m)))
    return (x - r_x, u - r_u) + weights, tuple(hessians)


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
    globalisation: str = "line_search",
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
    globalisation : {"line_search", "none"}
        "line_search" (default): Newton's step is shortened by a backtracking line search on
        the collocation residual (Armijo's rule; status 8 when the step length would fall
        below :data:`~controllers.pseudospectral.globalisation.MIN_STEP_LENGTH`), and a control
        Hessian that is not positive definite at a node is shifted to a definite one
        (``regularised_nodes`` counts the shifts; status 9 when the converged point still needs
        one: not a minimum). Full steps are taken where they decrease the residual enough, and
        then the iterates are exactly those of "none". With ``method="ql"`` only the shift
        applies (the paper's step is not Newton's, so not a descent direction of the
        residual). "none": plain full steps, status 6 for an indefinite control Hessian.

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
        globalisation=globalisation,
    )
    x0, t0 = check_inputs(problem, x0, t0, options)
    if not isinstance(bounds_continuation, bool | np.bool_):
        raise TypeError(f"bounds_continuation must be a bool, got {bounds_continuation!r}")
    n, m, horizon = problem.n_states, problem.n_controls, problem.horizon
    key = (int(degree), float(alpha), float(beta), horizon)
    grid = _grid(*key)
    t = t0 + 0.5 * horizon * (grid.nodes + 1.0)
    references = problem.check_outputs("references", None, None, t)
    x_desired, u_desired = references = tuple(np.asarray(v, dtype=float) for v in references)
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
    general = problem.general_cost
    general_terminal = general is not None and general.terminal_cost is not None
    regularise = globalisation == "line_search"
    line_search = regularise and method == "newton"
    problem_bounds = problem.control_bounds
    phases = [problem_bounds]
    if problem_bounds is not None:
        # The dynamics are linearised about controls inside the box (the model may be
        # undefined outside it).
        u = np.clip(u, *problem_bounds)
        if bounds_continuation and not isinstance(guess, OCPResult):
            phases = [None]
        elif isinstance(guess, OCPResult) and guess.active is not None and not guess.active.any():
            # A warm start from a plan inside the box: the unbounded iteration first, whose
            # solution is the bounded one when it stays inside (no bound active, no
            # multiplier), at the unbounded iteration's cost.
            phases = [None]
    start = (x, u, lam)
    active = None
    system = None
    step_norms, step_lengths = [], []
    regularised_nodes = regularised_now = damped_iterations = 0
    status = 1
    iterations = 0
    while phases:
        bounds = phases.pop(0)
        # Each stage is its own semismooth Newton iteration.
        active_sets = None if bounds is None else ActiveSets()
        status = 1
        anchor = None  # the accepted iterate the current one was stepped from
        damping = ControlDamping(r)
        smallest_step = math.inf
        while iterations < max_iter:
            iterations += 1
            # The callbacks' outputs are checked on the first iteration of the problem's first
            # solve (shape and dtype); after that these are plain calls.
            iterate = _Iterate(problem, x, u, t)
            failure, step = None, math.nan
            if not iterate.finite:
                failure = 2
            else:
                f, a, b = iterate.f, iterate.a, iterate.b
                if system is None or not system.layout.holds(a, b):
                    layout = _condensed(*key, n, kinematic_pairs(a, b))
                    system = layout.bind(terminal_block, terminal_rhs, x0, use_kernels=use_kernels)
                if general_terminal:  # lam_N = ... + phi_x(x_N), linearised about this iterate
                    phi_x, phi_xx = general.terminal_at(x[-1])
                    system = system.layout.bind(
                        terminal_block + phi_xx, terminal_rhs + phi_x - phi_xx @ x[-1], x0,
                        use_kernels=use_kernels,
                    )  # fmt: skip
                curvature = _NO_CURVATURE
                if method == "newton":
                    curvature = problem.check_outputs("lagrangian_hessian", x, u, t, lam)
                if general is None:
                    weights = (x_desired, u_desired, running_weight, q, cross, r)
                else:
                    weights, curvature = _general_elimination_inputs(
                        problem, iterate, x, u, references, running_weight, curvature
                    )
                if damping.value:
                    curvature = (*curvature[:2], curvature[2] + damping.value * np.eye(m))
                    damped_iterations += 1
                # The control eliminated node by node (A~, W, G^ and the right-hand sides),
                # compiled for float64 callbacks; the same functions in numpy otherwise.
                terms = (
                    kernels if use_kernels and _all_float64(f, a, b, *curvature) else elimination
                )
                arguments = (terms, bounds, f, a, b, x, u, lam, weights)
                ok, a_tilde, coupling, g_hat, rhs_x, rhs_lam, solved, active = _eliminate(
                    *arguments, curvature
                )
                regularised_now = 0
                if not ok and regularise:
                    # G_uu is not positive definite at some node: shifted there (the same
                    # fixed point, another step to it).
                    curvature, regularised_now = _shifted_control_hessian(weights[5], curvature, m)
                    if regularised_now:
                        ok, a_tilde, coupling, g_hat, rhs_x, rhs_lam, solved, active = _eliminate(
                            *arguments, curvature
                        )
                if not ok:
                    failure = 6
                else:
                    try:
                        x_new, lam_new = system.solve(
                            linear_solver, a_tilde, coupling, g_hat, rhs_x, rhs_lam
                        )
                        u_new, step, finite = terms.control_update(u, solved, lam_new, x_new, x)
                        failure = None if finite else 2
                    except SingularMatrixError:
                        failure = 5
            step_norms.append(step)
            step_lengths.append(0.0)
            # The line search: the step that led here is kept when Newton's step from here is
            # sufficiently shorter (Armijo on the natural level function, free: this iteration
            # computed it) or, failing that, when the collocation residual fell enough (Armijo
            # on its sum of squares, for which Newton's step is a descent direction);
            # otherwise the iterate moves back along it, by a shorter step. After a change of
            # the active set the two steps are not comparable: the residual alone judges. A
            # step already below tol is kept as it is: along it both merits are at rounding
            # level (a bounded stage starting from a converged point takes such steps while
            # its active set settles).
            if anchor is not None and anchor.step >= tol:
                same_set = failure is None and (bounds is None or active.tobytes() == anchor.active)
                kept = same_set and sufficient_decrease(anchor.length, anchor.step**2, step**2)
                if not kept:
                    merit_data = (references, running_weight, (terminal_block, terminal_rhs),
                                  bounds, anchor.diagonal)  # fmt: skip
                    if anchor.residual is None:
                        anchor.residual = _residual(
                            grid, x0, problem, anchor.iterate, anchor.start, *merit_data
                        )
                    trial = math.inf
                    if failure is None:
                        trial = _residual(grid, x0, problem, iterate, (x, u, lam), *merit_data)
                    kept = sufficient_decrease(anchor.length, anchor.residual, trial)
                if not kept:
                    length = shorter_step(anchor.length, anchor.residual, trial)
                    if length < MIN_STEP_LENGTH:
                        x, u, lam = anchor.start
                        step_lengths[anchor.index] = 0.0
                        if damping.increase():  # a new, shorter step from the anchor
                            anchor = None
                            continue
                        status = 8
                        break
                    anchor.length = step_lengths[anchor.index] = length
                    x, u, lam = anchor.point()
                    continue
            if failure is not None:  # no step from here: the iteration ends as it always did
                step_norms.pop()
                step_lengths.pop()
                status = failure
                break
            regularised_nodes += regularised_now
            step_lengths[-1] = 1.0
            if anchor is not None:
                damping.adapt(anchor.length)
            if bounds is not None:
                # Exactly on the bounds (u + (bound - u) is the bound only up to rounding).
                u_new = np.where(active > 0, bounds[1], np.where(active < 0, bounds[0], u_new))
                changed = active_sets.record(active, step)
                if active_sets.returns >= MAX_ACTIVE_SET_RETURNS:
                    status = 7
                elif step < tol and not changed:
                    status = 0
                elif step > _DIVERGENCE_GROWTH * max(active_sets.smallest_step, tol):
                    status = 3
            else:
                smallest_step = min(smallest_step, step)
                if step < tol:
                    status = 0
                elif step > _DIVERGENCE_GROWTH * max(smallest_step, tol):
                    status = 3
            if line_search:
                anchor = _Anchor(
                    (x, u, lam), iterate, (x_new, u_new, lam_new), step, len(step_lengths) - 1,
                    None if active is None else active.tobytes(),
                    None if bounds is None else np.diagonal(weights[5] + curvature[2], 0, 1, 2),
                )  # fmt: skip
            x, u, lam = x_new, u_new, lam_new
            if status != 1:
                break
        if bounds is None and problem_bounds is not None:
            # The unbounded first phase: a solution inside the box is the bounded one;
            # otherwise the bounds close in stages from it; when it failed, the bounded
            # iteration starts from the guess.
            low, high = problem_bounds
            if status == 0 and np.all((u >= low) & (u <= high)):
                active = np.zeros(u.shape, dtype=np.int8)
                break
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
    if status == 0 and regularised_now:
        status = 9  # the last iterate's control Hessian was not positive definite

    cost = float(
        grid.weights
        @ _running_cost(np.concatenate([x - x_desired, u - u_desired], axis=1), running_weight)
        + _terminal_cost(problem, x[-1])
    )
    if general is not None:
        cost += float(grid.weights @ general.running_values(x, u, t))
        cost += general.terminal_value(x[-1])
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
        step_lengths=np.array(step_lengths),
        regularised_nodes=regularised_nodes,
        damped_iterations=damped_iterations,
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
