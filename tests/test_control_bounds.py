"""Box bounds on the control: the semismooth Newton solve against independent truths.

- a closed form: the double integrator's minimum-energy transfer with a saturated input, whose
  optimal control is the linear function of the unbounded problem's minimum principle clipped
  to the bounds (its two coefficients solved here from the boundary conditions);
- the direct LGL transcription by CasADi + IPOPT with the same bounds (a different
  discretisation of the same problem, the bounds as simple bounds of the NLP);
- the unbounded solver, when the bounds never bind.
"""

import importlib.util

import numpy as np
import pytest
from numpy.polynomial import Polynomial
from scipy.optimize import fsolve

from controllers.pseudospectral import OptimalControlProblem, solve_ocp
from controllers.tether.problems import (
    STATIONKEEPING_X0,
    retrieval_problem,
    rigid_dynamics_casadi,
    stationkeeping_problem,
)

HAS_CASADI = importlib.util.find_spec("casadi") is not None

# The double integrator x1'' = u on [0, 1] from rest at 0 to rest at TARGET, cost
# int u^2 / 2 plus a stiff terminal penalty S/2 |x(1) - (TARGET, 0)|^2 (the fixed final state
# as S grows; the closed form below is that of the penalised problem, exactly).
PENALTY = 1e4


def double_integrator(x, u, t):
    """x' for stacked copies of the double integrator, one per control: (x1, v1, x2, v2, ...)."""
    rates = np.empty_like(x)
    rates[:, 0::2] = x[:, 1::2]
    rates[:, 1::2] = u
    return rates


def transfer_problem(targets, low, high):
    m = len(targets)
    terminal = np.zeros(2 * m)
    terminal[0::2] = targets
    return OptimalControlProblem(
        double_integrator,
        2 * m,
        m,
        1.0,
        np.zeros((2 * m, 2 * m)),
        np.eye(m),
        terminal_weight=PENALTY * np.eye(2 * m),
        terminal_target=terminal,
        control_bounds=(low, high),
    )


def clipped_line(a, b, low, high, t):
    return np.clip(a + b * np.asarray(t), low, high)


def line_integrals(a, b, low, high):
    """(int u, int (1 - t) u, int u^2 / 2) over [0, 1] for u = clip(a + b t, low, high),
    exactly: a polynomial on each piece between the kinks."""
    kinks = [(bound - a) / b for bound in (low, high) if np.isfinite(bound) and b != 0.0]
    cuts = sorted({0.0, 1.0, *[k for k in kinks if 0.0 < k < 1.0]})
    totals = np.zeros(3)
    for start, end in zip(cuts[:-1], cuts[1:], strict=False):
        middle = clipped_line(a, b, low, high, 0.5 * (start + end))
        on_line = low < middle < high
        piece = Polynomial([a, b]) if on_line else Polynomial([middle])
        for i, integrand in enumerate((piece, Polynomial([1.0, -1.0]) * piece, 0.5 * piece**2)):
            antiderivative = integrand.integ()
            totals[i] += antiderivative(end) - antiderivative(start)
    return totals


def saturated_transfer(target, low, high):
    """The closed form of one axis: u = clip(a + b t) and J.

    The minimum principle: H = u^2/2 + l1 v + l2 u, l1' = 0, l2' = -l1, so the unbounded
    minimiser -l2 is a + b t with b = l1, and the minimiser over [low, high] is its clip. The
    terminal conditions l(1) = S (x(1) - target) give b = S (x1(1) - target) and
    -(a + b) = S v(1), with x1(1) = int (1 - t) u and v(1) = int u: two scalar equations.
    """

    def residual(z):
        a, b = z
        velocity, position, _ = line_integrals(a, b, low, high)
        return [b - PENALTY * (position - target), a + b + PENALTY * velocity]

    a, b = fsolve(residual, [6.0 * target, -12.0 * target], xtol=1e-13)
    assert np.abs(residual([a, b])).max() < 1e-8
    velocity, position, energy = line_integrals(a, b, low, high)
    cost = energy + 0.5 * PENALTY * ((position - target) ** 2 + velocity**2)
    return a, b, cost


def test_saturated_double_integrator_matches_the_closed_form():
    """The unbounded optimum 6 - 12 t peaks at 6 > 5: the optimum is saturated at both ends.

    The control has two kinks, so the collocation converges algebraically, not spectrally: the
    errors at N = 10, 20, 40 shrink by more than 10x per doubling, then level off at the
    resolution of the kinks (~1e-6 relative in J). The tolerances at N = 40 are set there.
    """
    umax = 5.0
    a, b, cost = saturated_transfer(1.0, -umax, umax)
    assert a > umax and a + b < -umax  # saturated at both ends, as the test intends
    problem = transfer_problem([1.0], -umax, umax)
    cost_errors, control_errors = [], []
    for degree in (10, 20, 40):
        result = solve_ocp(problem, [0.0, 0.0], degree=degree, max_tail_ratio=1.0)
        assert result.success, result
        cost_errors.append(abs(result.cost - cost))
        control_errors.append(
            np.abs(result.u[:, 0] - clipped_line(a, b, -umax, umax, result.t)).max()
        )
        line = a + b * result.t
        clear = np.abs(np.abs(line) - umax) > 0.2  # nodes away from the kinks
        np.testing.assert_array_equal(result.active[clear, 0], (np.abs(line) > umax)[clear])
    assert cost_errors[1] < cost_errors[0] / 10 and cost_errors[2] < cost_errors[1] / 10
    assert control_errors[2] < control_errors[0] / 10
    assert cost_errors[2] < 2e-6 * cost
    assert control_errors[2] < 5e-3 * umax


def test_per_component_bounds_on_two_controls():
    """Two independent axes, one bounded on both sides, one only above (-inf below): each axis
    matches its own closed form, and the kernels match the numpy reference.

    The second axis has one kink, off-centre, whose error does not cancel as the symmetric
    pair of the first test does: measured, its J error is 1e-3 at N = 20, 3e-4 at N = 40 and
    3e-5 at N = 80 (relative), so the comparison is at N = 80, after a check that the error
    falls from N = 20.
    """
    targets, low, high = [1.0, 0.4], np.array([-5.0, -np.inf]), np.array([5.0, 2.0])
    problem = transfer_problem(targets, low, high)
    truths = [saturated_transfer(target, low[i], high[i]) for i, target in enumerate(targets)]
    total = sum(cost for _, _, cost in truths)
    coarse, fine = (
        solve_ocp(problem, np.zeros(4), degree=degree, max_tail_ratio=1.0) for degree in (20, 80)
    )
    results = [
        solve_ocp(problem, np.zeros(4), degree=40, use_kernels=kernels, max_tail_ratio=1.0)
        for kernels in (True, False)
    ]
    for result in (coarse, fine, *results):
        assert result.success, result
        assert result.active.any(axis=0).all()  # both axes meet their bounds
    # To rounding, relative to the scale of each array (the stiff penalty amplifies it; at
    # N = 80 the condition of the system does too, so the paths are compared at N = 40).
    # The costates inherit PENALTY times the rounding of x(1) (lam(1) = S (x(1) - target)).
    for name, scale in (("u", 1.0), ("x", 1.0), ("lam", PENALTY)):
        ours, reference = getattr(results[0], name), getattr(results[1], name)
        atol = 1e-12 * scale * np.abs(reference).max()
        np.testing.assert_allclose(ours, reference, rtol=0, atol=atol)
    np.testing.assert_array_equal(results[0].active, results[1].active)
    for axis, (a, b, _) in enumerate(truths):
        truth = clipped_line(a, b, low[axis], high[axis], fine.t)
        assert np.abs(fine.u[:, axis] - truth).max() < 5e-4 * np.abs(truth).max()
    error = abs(fine.cost - total)
    assert error < abs(coarse.cost - total) / 10
    assert error < 2e-5 * total


@pytest.mark.parametrize("method", ["newton", "ql"])
def test_bounds_hold_exactly_and_the_kernels_match_the_reference(method):
    """Table 1's problem with u <= 2.5 (the unbounded optimum reaches 3.06): every nodal
    control is inside the box, those at the bound exactly equal to it, and the compiled and
    numpy paths agree."""
    problem = stationkeeping_problem().with_control_bounds((-np.inf, 2.5))
    results = [
        solve_ocp(problem, STATIONKEEPING_X0, degree=40, method=method, use_kernels=kernels)
        for kernels in (True, False)
    ]
    for result in results:
        assert result.success, result
        assert result.u.max() <= 2.5
        assert result.active.sum() > 5
        assert np.all(result.u[result.active] == 2.5)
        assert np.all(result.u[~result.active] < 2.5)
        # Between the nodes too: the interpolated plan is clipped to the bounds.
        assert result.interpolate(np.linspace(0.0, 6.0, 601))[1].max() <= 2.5
    for name in ("x", "u", "lam"):  # to rounding, relative to the scale of each array
        reference = getattr(results[1], name)
        atol = 1e-12 * np.abs(reference).max()
        np.testing.assert_allclose(getattr(results[0], name), reference, rtol=0, atol=atol)
    np.testing.assert_array_equal(results[0].active, results[1].active)


def test_bounds_that_never_bind_give_the_unbounded_answer():
    for problem, x0, bounds in (
        (stationkeeping_problem(), STATIONKEEPING_X0, (-np.inf, 3.5)),
        (retrieval_problem(), np.array([0.3, 0.0, 1.0, 0.0]), (0.0, 8.0)),
    ):
        free = solve_ocp(problem, x0, degree=40)
        bounded = solve_ocp(problem.with_control_bounds(bounds), x0, degree=40)
        assert free.success and bounded.success
        assert free.u.min() > bounds[0] and free.u.max() < bounds[1]
        assert not bounded.active.any()
        # The unbounded phase's solution is inside the box, so it is the answer as it is.
        np.testing.assert_array_equal(bounded.x, free.x)
        np.testing.assert_array_equal(bounded.u, free.u)
        assert bounded.cost == free.cost and bounded.iterations == free.iterations
        assert free.active is None
        # A warm start from that plan (as the receding-horizon policy makes) tries the
        # unbounded iteration first too, and keeps its solution: the same as without bounds.
        moved = x0 + 1e-3
        warm_free = solve_ocp(problem, moved, degree=40, guess=free)
        warm_bounded = solve_ocp(
            problem.with_control_bounds(bounds), moved, degree=40, guess=bounded
        )
        np.testing.assert_array_equal(warm_bounded.u, warm_free.u)
        assert not warm_bounded.active.any()


def test_without_continuation_the_semismooth_iteration_finds_the_same_optimum():
    """On the linear-quadratic transfer the bounded iteration needs no continuation: from the
    guess directly it converges to the same nodal solution."""
    problem = transfer_problem([1.0], -5.0, 5.0)
    staged = solve_ocp(problem, [0.0, 0.0], degree=30)
    direct = solve_ocp(problem, [0.0, 0.0], degree=30, bounds_continuation=False)
    assert staged.success and direct.success
    np.testing.assert_array_equal(direct.active, staged.active)
    np.testing.assert_allclose(direct.u, staged.u, rtol=0, atol=1e-9)
    with pytest.raises(TypeError, match="bounds_continuation"):
        solve_ocp(problem, [0.0, 0.0], bounds_continuation="yes")


def test_a_warm_start_from_a_bounded_plan_converges_with_the_same_active_set():
    problem = stationkeeping_problem().with_control_bounds((-np.inf, 2.5))
    cold = solve_ocp(problem, STATIONKEEPING_X0, degree=30)
    again = solve_ocp(problem, STATIONKEEPING_X0, degree=30, guess=cold)
    assert cold.success and again.success
    assert again.iterations <= 3
    np.testing.assert_array_equal(again.active, cold.active)
    np.testing.assert_allclose(again.u, cold.u, rtol=0, atol=1e-8)


@pytest.mark.parametrize(
    ("bounds", "error"),
    [
        ((1.0, 0.0), ValueError),  # low > high
        (([0.0, 1.0], 2.0), ValueError),  # wrong shape for one control
        ((np.nan, 1.0), ValueError),
        ((0.0, np.nan), ValueError),
        ((np.inf, np.inf), ValueError),  # admits no control
        ((0.0,), TypeError),
        ("0, 1", TypeError),
        ((0.0, "high"), TypeError),
    ],
)
def test_bad_bounds_are_rejected_with_the_argument_named(bounds, error):
    with pytest.raises(error, match="control_bounds"):
        OptimalControlProblem(
            double_integrator, 2, 1, 1.0, np.zeros((2, 2)), 1.0, control_bounds=bounds
        )
    with pytest.raises(error, match="control_bounds"):
        stationkeeping_problem().with_control_bounds(bounds)


def _peer_gap(problem, x0, degree):
    from controllers.peers.casadi_lgl import solve_lgl_ipopt

    ours = solve_ocp(problem, x0, degree=degree, max_tail_ratio=1.0)
    peer = solve_lgl_ipopt(problem, rigid_dynamics_casadi, x0, degree)
    assert ours.success, ours
    assert peer.success, peer.status
    low, high = problem.control_bounds
    # IPOPT relaxes bounds by its bound_relax_factor (1e-8, relative) in the interior.
    slack = 1e-7 * (1.0 + np.abs(np.where(np.isfinite(low), low, high)))
    assert np.all(peer.u >= low - slack) and np.all(peer.u <= high + slack)
    peer_active = (peer.u <= low + 1e-6) | (peer.u >= high - 1e-6)
    return abs(ours.cost - peer.cost) / peer.cost, ours.active, peer_active


@pytest.mark.skipif(not HAS_CASADI, reason="needs the peers extra (CasADi)")
@pytest.mark.parametrize(
    ("name", "x0", "bounds"),
    [
        ("stationkeeping", STATIONKEEPING_X0, (-np.inf, 2.5)),
        ("retrieval", np.array([0.0, 0.0, 1.0, -1.0]), (0.0, 8.0)),
        ("retrieval", np.array([0.5, 0.5, 0.5, -0.5]), (0.0, 8.0)),
    ],
)
def test_active_bounds_agree_with_the_ipopt_direct_transcription(name, x0, bounds):
    """The two discretisations converge to the same bounded optimum: the gap in J falls by
    more than 4x from N = 20 to N = 40, i.e. at least at second order (the control has kinks
    where it meets the bound, so neither method converges spectrally; measured, the gap
    falls as N^-2.5 to N^-6 on these problems, to 6e-4 to 4e-6 relative at N = 40; for the
    unbounded problems it is ~5e-6 at N = 40 on Table 1's problem and ~1e-11 on the
    retrieval), and the active sets agree but for at most two nodes beside the kinks."""
    base = stationkeeping_problem() if name == "stationkeeping" else retrieval_problem()
    problem = base.with_control_bounds(bounds)
    coarse, _, _ = _peer_gap(problem, x0, 20)
    gap, ours, peer = _peer_gap(problem, x0, 40)
    assert ours.any()
    assert gap < coarse / 4
    assert gap < 1e-3
    assert np.sum(ours[:, 0] != peer[:, 0]) <= 2
