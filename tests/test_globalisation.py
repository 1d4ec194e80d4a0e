"""The globalised Newton iteration (``globalisation="line_search"``): full steps unchanged where
plain Newton converges, convergence where it fails, checked against a second method."""

import importlib.util

import numpy as np
import pytest
from scipy.integrate import solve_bvp

from controllers.pseudospectral import OptimalControlProblem, solve_ocp
from controllers.tether import STATIONKEEPING_X0, retrieval_problem, stationkeeping_problem

HAS_CASADI = importlib.util.find_spec("casadi") is not None


def _same_iterates(first, second):
    assert first.status == second.status and first.iterations == second.iterations
    for name in ("x", "u", "lam", "step_norms"):
        np.testing.assert_array_equal(getattr(first, name), getattr(second, name))
    assert first.cost == second.cost


@pytest.mark.parametrize("degree", [20, 30, 40, 50, 60])
def test_full_steps_leave_table1_bit_for_bit(degree):
    """Every full Newton step of Table 1's solves passes the line search's test, so the
    iterates are exactly those of plain Newton (and the paper's QL takes no line search)."""
    problem = stationkeeping_problem()
    for method, terminal in (("newton", "exact"), ("ql", "paper")):
        runs = [
            solve_ocp(
                problem, STATIONKEEPING_X0, degree=degree, method=method,
                terminal_costate=terminal, globalisation=globalisation,
            )
            for globalisation in ("line_search", "none")
        ]  # fmt: skip
        _same_iterates(*runs)
        assert np.all(runs[0].step_lengths == 1.0)
        assert runs[0].regularised_nodes == runs[0].damped_iterations == 0


def test_full_steps_leave_a_bounded_solve_bit_for_bit():
    problem = stationkeeping_problem().with_control_bounds((-np.inf, 2.5))
    runs = [
        solve_ocp(problem, STATIONKEEPING_X0, degree=30, globalisation=globalisation)
        for globalisation in ("line_search", "none")
    ]
    _same_iterates(*runs)
    np.testing.assert_array_equal(runs[0].active, runs[1].active)
    assert runs[0].success and np.all(runs[0].step_lengths == 1.0)


@pytest.mark.skipif(not HAS_CASADI, reason="needs the peers extra (CasADi)")
@pytest.mark.parametrize("orbits", [1.0, 1.5])
def test_line_search_solves_a_retrieval_where_newton_diverges(orbits):
    """One and 1.5 orbits of the open-loop-unstable retrieval from a constant guess: plain
    Newton's steps blow up (status 3); the line search converges to the optimum that IPOPT's
    direct transcription finds from the same guess (measured relative gap in J 4e-8 and 4e-7
    at N = 60: the two discretisations of the same optimum)."""
    from controllers.peers.casadi_lgl import solve_lgl_ipopt
    from controllers.tether import rigid_dynamics_casadi

    problem = retrieval_problem(horizon=2 * np.pi * orbits)
    x0 = np.array([0.0, 0.0, 1.0, 0.0])
    plain = solve_ocp(problem, x0, degree=60, globalisation="none")
    assert plain.status == 3
    ours = solve_ocp(problem, x0, degree=60)
    assert ours.success, ours.message
    assert np.any(ours.step_lengths < 1.0) and ours.damped_iterations > 0
    peer = solve_lgl_ipopt(problem, rigid_dynamics_casadi, x0, 60)
    assert peer.success, peer.status
    assert abs(ours.cost - peer.cost) < 1e-6 * peer.cost
    np.testing.assert_allclose(ours.u, peer.u, rtol=0, atol=1e-3 * np.abs(peer.u).max())


def test_a_failed_line_search_is_reported():
    """Three orbits: the line search finds no acceptable step (status 8) where plain Newton
    diverges; the result is the last accepted iterate, not a wild one."""
    problem = retrieval_problem(horizon=6 * np.pi)
    result = solve_ocp(problem, [0.0, 0.0, 1.0, 0.0], degree=60)
    assert not result.success and result.status == 8
    assert "line search failed" in result.message
    assert np.isfinite(result.cost) and np.all(np.isfinite(result.x))


# --- Smooth actuator saturation: an indefinite control Hessian ---------------------------------
U_MAX = 1.0


def saturated_pendulum(x, u, t):
    """theta'' = -sin theta + u_max tanh(v / u_max): the torque saturates smoothly, so
    G_uu = R + lam_2 u_max d^2 tanh / dv^2 turns negative where lam_2 tanh(v / u_max) is
    large enough."""
    return np.stack([x[:, 1], -np.sin(x[:, 0]) + U_MAX * np.tanh(u[:, 0] / U_MAX)], axis=1)


def swing_up_problem():
    return OptimalControlProblem(
        saturated_pendulum, 2, 1, 5.0, np.diag([1.0, 0.1]), 0.1,
        terminal_weight=10 * np.eye(2), terminal_target=[np.pi, 0.0], x_desired=[np.pi, 0.0],
    )  # fmt: skip


@pytest.mark.slow
def test_swing_up_with_a_saturating_actuator_converges_from_random_starts():
    """50 random starts (angle uniform on [-pi, pi], rate on [-1, 1]), the first guess the
    upright desired trajectory. Plain Newton (measured: 5 of 50) mostly stops at an indefinite
    G_uu (status 6) or the iteration limit; the globalised iteration converges from all 50
    (measured), shifting and damping G_uu on the way.

    Each converged plan is a root of the collocated conditions that persists under refinement:
    plain Newton at N = 45 started from it converges in a few iterations. The swing-up's fast
    reversals are not fully resolved at N = 30 (J moves by up to 3.0 % from N = 30 to 45,
    measured), and an extremal need not be a minimum (the pointwise Legendre-Clebsch test
    cannot see conjugate points): the plans are compared with IPOPT on the retrieval below."""
    problem = swing_up_problem()
    rng = np.random.default_rng(0)
    starts = np.column_stack([rng.uniform(-np.pi, np.pi, 50), rng.uniform(-1.0, 1.0, 50)])
    plain = [solve_ocp(problem, x0, degree=30, globalisation="none") for x0 in starts]
    ours = [solve_ocp(problem, x0, degree=30) for x0 in starts]
    assert sum(r.success for r in plain) <= 10
    assert sum(r.status == 6 for r in plain) >= 20
    assert sum(r.success for r in ours) >= 49
    assert sum(r.regularised_nodes for r in ours) > 0
    for x0, result in zip(starts, ours, strict=True):
        if result.success:
            finer = solve_ocp(problem, x0, degree=45, guess=result, globalisation="none")
            assert finer.success and finer.iterations <= 8, finer.message
            assert abs(finer.cost - result.cost) < 0.05 * result.cost


def test_kernels_and_reference_agree_on_a_globalised_solve():
    """A start that needs the shift, the damping and shortened steps: the compiled and numpy
    paths take the same decisions and reach the same plan."""
    problem = swing_up_problem()
    runs = [
        solve_ocp(problem, [1.0, 0.2], degree=30, use_kernels=kernels) for kernels in (True, False)
    ]
    assert runs[0].success and runs[1].success
    assert runs[0].regularised_nodes > 0 and np.any(runs[0].step_lengths < 1.0)
    assert runs[0].iterations == runs[1].iterations
    # The same steps accepted, rejected and shortened; the lengths agree to rounding.
    np.testing.assert_array_equal(runs[0].step_lengths == 1.0, runs[1].step_lengths == 1.0)
    np.testing.assert_allclose(runs[0].step_lengths, runs[1].step_lengths, rtol=1e-8)
    np.testing.assert_allclose(runs[0].u, runs[1].u, rtol=0, atol=1e-9)


# --- A stationary point that is not a minimum --------------------------------------------------
def double_well_problem():
    """x' = -x + u, L = x^2 / 2 + u^4 / 4 - u^2 / 2 (R = 0): H_u = u^3 - u + lam, so u = 0 with
    x = lam = 0 satisfies the necessary conditions from x0 = 0, but G_uu = 3 u^2 - 1 = -1 there:
    a maximum of H in u. The minima are the two symmetric branches near u = +-1."""
    return OptimalControlProblem(
        lambda x, u, t: -x + u, 1, 1, 2.0, 1.0, 0.0,
        running_cost=lambda x, u, t: u[:, 0] ** 4 / 4 - u[:, 0] ** 2 / 2,
    )  # fmt: skip


def test_a_stationary_point_with_an_indefinite_control_hessian_is_reported():
    problem = double_well_problem()
    plain = solve_ocp(problem, [0.0], degree=20, globalisation="none")
    assert plain.status == 6
    saddle = solve_ocp(problem, [0.0], degree=20)
    assert saddle.status == 9 and not saddle.success
    assert "Legendre-Clebsch" in saddle.message
    assert saddle.regularised_nodes > 0


def test_from_off_the_saddle_the_globalised_iteration_finds_a_minimum():
    """From u = 0.3 the shifted steps lead to the minimum on the positive branch (status 0),
    checked against solve_bvp on the necessary conditions with u the largest root of
    u^3 - u + lam = 0; the branch from u = -0.3 is its mirror image with the same J."""
    problem = double_well_problem()
    plus = solve_ocp(problem, [0.0], degree=30, guess=(0.0, 0.3), tol=1e-12)
    minus = solve_ocp(problem, [0.0], degree=30, guess=(0.0, -0.3), tol=1e-12)
    assert plus.success and minus.success, (plus.message, minus.message)
    assert plus.regularised_nodes > 0
    np.testing.assert_allclose(minus.u, -plus.u, atol=1e-10)
    assert minus.cost == pytest.approx(plus.cost, abs=1e-12)

    def largest_root(lam):
        u = np.ones_like(lam)
        for _ in range(50):  # Newton from u = 1 stays on the upper branch for |lam| < 0.38
            u = u - (u**3 - u + lam) / (3 * u**2 - 1)
        return u

    def odes(t, y):
        x, lam, _ = y
        u = largest_root(lam)
        return np.vstack([-x + u, -(x - lam), x**2 / 2 + u**4 / 4 - u**2 / 2])

    def bc(ya, yb):
        return np.array([ya[0], yb[1], ya[2]])

    t = np.linspace(0.0, 2.0, 40)
    sol = solve_bvp(odes, bc, t, np.zeros((3, t.size)), tol=1e-10, max_nodes=100000)
    assert sol.success, sol.message
    assert plus.cost == pytest.approx(sol.sol(2.0)[2], abs=1e-8)
    y = sol.sol(plus.t)
    np.testing.assert_allclose(plus.u[:, 0], largest_root(y[1]), atol=1e-8)
    assert plus.cost < saddle_cost()


def saddle_cost():
    return solve_ocp(double_well_problem(), [0.0], degree=20).cost  # 0: u = x = 0 throughout


def test_bad_globalisation_option_is_rejected():
    with pytest.raises(ValueError, match="globalisation"):
        solve_ocp(stationkeeping_problem(), STATIONKEEPING_X0, globalisation="trust_region")
