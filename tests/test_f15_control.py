"""F-15 control through the fault: the linear prior model, its fault terms, the three policies."""

import json

import numpy as np
import pytest
from script_loading import load_script

from controllers.f15 import (
    REDUCED,
    FaultAdaptiveRHC,
    LinearF15Model,
    euler_state_derivative,
)
from tether_env.envs.f15_fault import F15FaultEnv

_DEG = np.pi / 180.0


@pytest.fixture(scope="module")
def model():
    env = F15FaultEnv()
    return LinearF15Model(env.plant, env.trim)


def _nonlinear_rates(model, dx, du, p=None):
    """Derivative of the reduced flight state of the nonlinear plant at trim + (dx, du), the
    actuators at their commanded deflection (the quasi-static assumption of the model)."""
    xf = model.x_trim.copy()
    xf[REDUCED] += dx
    u = model.u_trim.copy()
    u[[0, 1, 2, 3, 4]] += du[[0, 0, 1, 2, 3]]
    k = np.ones(2) if p is None else p[0]
    b = np.zeros(2) if p is None else p[1]
    xf[12:14] = k * u[:2] + b
    xf[14:16] = u[2:4]
    return euler_state_derivative(model.plant, xf, u)[0][REDUCED]


def test_linear_model_predicts_the_nonlinear_plant_to_second_order(model):
    """Away from the |β| kink of the drag table (v = 0: its complex-step slope there is the
    mean of both sides), the linearisation error is quadratic in the perturbation."""
    rng = np.random.default_rng(0)
    dx = rng.normal(size=11) * np.array([5, 2, 0, 1, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01])
    du = rng.normal(size=4) * np.array([0.01, 0.01, 0.01, 0.01])
    errors = []
    for scale in (1.0, 0.5):
        linear = model.A @ (scale * dx) + model.B @ (scale * du)
        errors.append(np.abs(_nonlinear_rates(model, scale * dx, scale * du) - linear).max())
    assert errors[0] < 0.01
    assert errors[1] / errors[0] == pytest.approx(0.25, abs=0.03)


def test_fault_terms_reproduce_the_nonlinear_plant_with_a_locked_stabilator(model):
    """Locked at -3° (on the trim's side of zero, so that the |δ| drag term stays linear)."""
    k, b = np.array([0.0, 1.0]), np.array([-3.0 * _DEG, 0.0])
    gain, offset = model.effective_fault(k, b, model.u_trim[0])
    np.testing.assert_allclose(gain, k)
    B, c = model.faulty(gain, offset)
    du = np.array([0.5 * _DEG, 0.0, 0.0, 0.0])
    exact = _nonlinear_rates(model, np.zeros(11), du, (k, b))
    assert np.abs(B @ du + c - exact).max() < 1e-3 * np.abs(exact).max()
    # Re-trim: the steady state of the faulty model balances the nonlinear aircraft's moments
    # (its forces less well: it flies 0.16° of sideslip, where the |β| drag kink acts).
    x_ss, u_ss = model.steady_state(B, c)
    np.testing.assert_allclose(model.A @ x_ss + B @ u_ss + c, 0.0, atol=1e-10)
    residual = _nonlinear_rates(model, x_ss, u_ss, (k, b))
    assert np.abs(residual[6:9]).max() < 0.02 * np.abs(c[6:9]).max()


def test_effective_fault_keeps_the_estimated_deflection_and_clips_the_gain(model):
    k, b, command = np.array([-8.0, 1.4]), np.array([-11 * _DEG, 0.3 * _DEG]), -5.0 * _DEG
    gain, offset = model.effective_fault(k, b, command)
    np.testing.assert_allclose(gain, [0.0, 1.0])
    trim = model.u_trim[:2]
    np.testing.assert_allclose(gain * (command - trim) + offset, k * command + b - trim)


def test_lqr_stabilises_the_nominal_and_the_locked_model(model):
    assert np.linalg.eigvals(model.A - model.B @ model.lqr_gain).real.max() < 0
    B, _ = model.faulty(np.array([0.0, 1.0]), np.zeros(2))
    gain, _ = model.gain(model.A, B)
    assert np.linalg.eigvals(model.A - B @ gain).real.max() < 0


def test_receding_horizon_plan_is_the_lqr_of_the_estimated_model(model):
    """With the Riccati solution as terminal weight and no constraints, the first control of the
    plan is the LQR law about the re-trimmed point (a closed form)."""
    rhc = FaultAdaptiveRHC(model)
    estimate = np.concatenate([model.x_trim, [0.0, 1.0, 1.0 * _DEG, 0.0]])
    estimate[4] += 1.0 * _DEG
    estimate[8] += 0.5 * _DEG
    action, _ = rhc.predict(estimate, episode_start=np.array([True]))
    gain, offset = model.effective_fault(estimate[16:18], estimate[18:20], model.u_trim[0])
    B, c = model.faulty(gain, offset)
    K, _ = model.gain(model.A, B)
    x_ss, u_ss = model.steady_state(B, c)
    x, _, _ = model.split(estimate)
    expected = np.clip(model.to_action(u_ss - K @ (x - x_ss)), -1, 1)
    assert rhc.rhc.logs[0].status == [0]
    np.testing.assert_allclose(action, expected, atol=2e-3)


@pytest.mark.slow
def test_control_script_figures_on_one_seed(tmp_path):
    out = tmp_path / "control.json"
    load_script("f15_control.py").main(
        ["--seeds", "1", "--episode-time", "3", "--onset", "1", "1", "--faults", "hard_over",
         "--json", str(out)]
    )  # fmt: skip
    document = json.loads(out.read_text())
    results = document["faults"]["hard_over"]
    assert set(results) == {"lqr", "adaptive_rhc", "oracle_rhc"}
    for r in results.values():
        assert {"cost_pre_fault", "cost_post_fault", "loss_of_control_rate", "control_effort",
                "recovery_s", "decision_latency_ms"} <= set(r)  # fmt: skip
        assert r["decision_latency_ms"]["decisions"] == 150
    for name in ("adaptive_rhc", "oracle_rhc"):
        assert results[name]["loss_of_control_rate"] == 0.0
        assert results[name]["solver_failures"] == 0
        assert results[name]["solver_latency_ms"]["median"] < 20.0
    assert results["adaptive_rhc"]["filter_fallbacks"] == 0
    post = {name: r["cost_post_fault"]["mean"] for name, r in results.items()}
    assert post["oracle_rhc"] < post["lqr"]
    assert post["adaptive_rhc"] < post["lqr"]


def test_bounded_retrim_after_a_hard_over_respects_the_aileron_stop(model):
    """A +5° hard-over needs about 19.5° of aileron; with 90 % of the travel allowed the trim
    pins the aileron at 18° and still balances the linear model exactly."""
    gain, offset = model.effective_fault(np.array([0.0, 1.0]), np.array([5 * _DEG, 0.0]), 0.0)
    B, c = model.faulty(gain, offset)
    free_x, free_u = model.steady_state(B, c, travel=10.0)
    assert -20 * _DEG < free_u[1] < -18 * _DEG
    x, u = model.steady_state(B, c, travel=0.9)
    assert u[1] == pytest.approx(0.9 * model.control_low[1])
    assert np.all(u >= 0.9 * model.control_low - 1e-12) and np.all(u <= 0.9 * model.control_high)
    np.testing.assert_allclose(model.A @ x + B @ u + c, 0.0, atol=1e-10)


def test_a_fault_estimate_within_the_deflection_resolution_is_flown_on_the_nominal_model(model):
    """Without excitation the filter fixes only the deflection at the command flown: a k̂ far
    from 1 whose b̂ makes up for it there is a healthy surface to within the resolution. It
    gathers no evidence, and the controller flies the nominal model, whose unconstrained plan
    is the trim LQR's action (a closed form)."""
    rhc = FaultAdaptiveRHC(model)
    command, resolution = model.u_trim[0], rhc.fault_resolution[1]
    k = np.array([0.75, 1.7])
    b = (1.0 - k) * command + np.array([0.6, -0.6]) * resolution
    estimate = np.concatenate([model.x_trim, k, b])
    estimate[4] += 1.0 * _DEG
    estimate[8] += 0.5 * _DEG
    for step in range(20):
        action, _ = rhc.predict(estimate, episode_start=np.array([step == 0]))
    np.testing.assert_array_equal(rhc.fault_evidence, [0.0, 0.0])
    np.testing.assert_array_equal(rhc.confirmed, [False, False])
    assert rhc.rebuilds == 1
    x, _, _ = model.split(estimate)
    np.testing.assert_allclose(action, model.to_action(-model.lqr_gain @ x), atol=2e-3)
    gain, offset = rhc.model_fault(k, b, command, [True, False])
    expected = model.effective_fault(k, b, command)
    np.testing.assert_array_equal(gain, [expected[0][0], 1.0])
    np.testing.assert_array_equal(offset, [expected[1][0], 0.0])


def test_a_half_is_confirmed_faulty_by_its_accumulated_departure_and_released_when_spent(model):
    """The evidence is a CUSUM of (|d| − r) dt: a departure of r + e confirms after the first
    decision at which n e dt exceeds the threshold (a closed form), a one-decision excursion
    does not, and the half is released once departures below r have spent the evidence."""
    rhc = FaultAdaptiveRHC(model)
    r, h, dt = rhc.fault_resolution[1], rhc.fault_confirmation, rhc.control_dt
    command, healthy = -2.0 * _DEG, np.ones(2)
    excess = 0.4 * _DEG

    def offsets(left_departure):
        return np.array([left_departure, 0.0])

    assert not rhc.confirm_fault(healthy, offsets(r + excess), command).any()
    rhc.confirm_fault(healthy, offsets(0.0), command)
    np.testing.assert_array_equal(rhc.fault_evidence, [0.0, 0.0])
    needed = int(np.floor(h / (excess * dt))) + 1
    confirmed_at = None
    for n in range(1, 2 * needed):
        if rhc.confirm_fault(healthy, offsets(r + excess), command)[0] and confirmed_at is None:
            confirmed_at = n
    assert confirmed_at == needed
    assert rhc.fault_evidence[0] == pytest.approx((2 * needed - 1) * excess * dt)
    assert rhc.fault_evidence[1] == 0.0
    released_at = None
    for n in range(1, 4 * needed):
        if not rhc.confirm_fault(healthy, offsets(r - excess), command)[0]:
            released_at = n
            break
    # 2n − 1 equal steps up and down cancel to within rounding, which may leave one more.
    assert released_at in (2 * needed - 1, 2 * needed)
    assert rhc.fault_evidence[0] == 0.0
    with pytest.raises(ValueError, match="fault_confirmation"):
        FaultAdaptiveRHC(model, fault_confirmation=-1.0)


def test_after_a_lock_the_adaptive_controller_costs_no_more_than_the_lqr():
    """On training seeds (the results page reports seeds 0-9), 6 s episodes locked at 2 s:
    the fault-adaptive RHC behind the SR-UKF costs no more after the lock than the
    fault-unaware LQR on any seed. Re-trimming on every estimate costs 25 % more on seed 102."""
    script = load_script("f15_control.py")
    post = {}
    for name in ("lqr", "adaptive_rhc"):
        results, _ = script.run_controller(name, "locked", range(100, 104), 6.0, (2.0, 2.0))
        assert results["loss_of_control_rate"] == 0.0
        post[name] = np.array([m["cost_post_fault"] for m in results["per_seed"]])
    assert np.all(post["adaptive_rhc"] <= post["lqr"] * (1 + 1e-3))
