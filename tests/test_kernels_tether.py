"""Compiled flexible-tether integrator against the numpy reference (``use_kernels=False``).

The reference is the second method: the kernel is a scalar rewrite of it, so on the same state
the two agree to rounding, scaled to what each quantity is computed from (a bead's acceleration
is a difference of neighbouring pulls, a tension the stiffness times a strain of ~1e-3 taken from
lengths). Over a few samples of taut tether they must still agree to that level; with slack
segments the model itself magnifies a unit of the last place (a segment's force jumps at zero
stretch), so slack runs are compared over one sample only. Runs also under
``NUMBA_DISABLE_JIT=1``.
"""

import numpy as np
import pytest

from tether_env.physics import flexible_tether_kernels as kernels
from tether_env.physics.flexible_tether import FlexibleTether

RTOL = 1e-12
EPS = np.finfo(float).eps
CONFIGURATIONS = {
    "verlet": {},
    "rk4": {"integrator": "rk4"},
    "3d": {"three_dimensional": True},
    "3d-rk4-hill": {"three_dimensional": True, "integrator": "rk4", "gravity": "hill"},
    "hill": {"gravity": "hill"},
    "20-beads": {"n_beads": 20},
    "1-bead": {"n_beads": 1},
}


def _pair(kwargs, length=1.0, theta=0.1, rate=0.05, length_rate=-0.1):
    """(kernel model, reference model, hold tension), both at the same swinging equilibrium,
    moving out of plane too in 3-D."""
    models = FlexibleTether(**kwargs), FlexibleTether(use_kernels=False, **kwargs)
    for model in models:
        hold = model.reset_equilibrium(length, theta, rate, length_rate)
        if model.dim == 3:
            velocities = model.velocities
            velocities[1:, 2] = 0.02 * np.arange(1, model.n_beads + 1)
            model.set_state(model.positions, velocities)
    return (*models, hold)


def _cost(theta, rate, lam, lam_rate):
    return theta * theta + 0.5 * rate * rate + (lam - 0.5) ** 2 + lam_rate * lam_rate


def _assert_same_state(kernel, reference, rtol=RTOL):
    """Positions to ``rtol`` of the tether's size; velocities to ``rtol`` of their size plus
    the fastest bead mode's velocity at a strain of 1e-3 (a position's last place, moved at
    that mode's frequency, is a velocity error of the bead chain's stiffness)."""
    assert kernel.n_beads == reference.n_beads
    assert kernel.reeled_mass == reference.reeled_mass  # the same additions in the same order
    np.testing.assert_array_equal(kernel.masses, reference.masses)
    size = np.max(np.abs(reference.positions))
    np.testing.assert_array_less(np.abs(kernel.positions - reference.positions), rtol * size)
    velocity_scale = np.max(np.abs(reference.velocities)) + 1e-3 * reference.highest_mode * size
    np.testing.assert_array_less(
        np.abs(kernel.velocities - reference.velocities), rtol * velocity_scale
    )


def _assert_same_tensions(ours, theirs, stiffness):
    """Tensions to RTOL plus the rounding of a length magnified by the stiffness."""
    np.testing.assert_array_less(
        np.abs(np.asarray(ours) - theirs), RTOL * np.abs(theirs) + 1e3 * EPS * stiffness
    )


@pytest.mark.parametrize("name", CONFIGURATIONS)
def test_accelerations_agree_on_fixed_states(name):
    kernel, reference, hold = _pair(CONFIGURATIONS[name])
    rng = np.random.default_rng(3)
    base_p, base_v = reference.positions, reference.velocities
    for trial in range(20):
        p = base_p + 1e-3 * reference.rest_length * rng.normal(size=base_p.shape)
        v = base_v + 0.05 * rng.normal(size=base_v.shape)
        p[0] = v[0] = 0.0
        tension = 0.0 if trial == 0 else hold * rng.uniform(0.5, 2.0)
        ours = kernel.accelerations(p, v, tension)
        theirs = reference.accelerations(p, v, tension)
        reference.set_state(p, v)
        pulls = max(np.max(reference.segment_tensions(), initial=0.0), tension)
        scale = pulls / np.min(reference.masses) + 2 * np.max(np.abs(v)) + 3 * np.max(np.abs(p))
        np.testing.assert_array_less(np.abs(ours - theirs), RTOL * scale)
        kernel.set_state(p, v)
        _assert_same_tensions(
            kernel.segment_tensions(), reference.segment_tensions(), reference.stiffness
        )


@pytest.mark.parametrize("name", CONFIGURATIONS)
def test_taut_samples_agree_with_the_reference(name):
    kernel, reference, hold = _pair(CONFIGURATIONS[name])
    for k in range(5):
        u = hold * (1.2 + 0.1 * np.sin(k))
        ours, theirs = kernel.advance(u, 0.01, _cost), reference.advance(u, 0.01, _cost)
        assert (ours.substeps, ours.slack, ours.beads_reeled) == (
            theirs.substeps,
            theirs.slack,
            theirs.beads_reeled,
        )
        assert ours.cost == pytest.approx(theirs.cost, rel=RTOL)
        _assert_same_tensions(ours.tip_tension, theirs.tip_tension, reference.stiffness)
        _assert_same_state(kernel, reference)


@pytest.mark.parametrize("name", ["verlet", "rk4", "3d"])
def test_beads_reeled_in_are_booked_as_the_reference_does(name):
    # the first element just outside the capture radius and the tether reeled in fast
    kernel, reference, hold = _pair(CONFIGURATIONS[name], length=0.83, length_rate=-0.4)
    reeled = 0
    for _ in range(30):
        ours, theirs = kernel.advance(2 * hold, 0.01), reference.advance(2 * hold, 0.01)
        assert ours.beads_reeled == theirs.beads_reeled
        reeled += ours.beads_reeled
        _assert_same_state(kernel, reference, rtol=1e-11)
    assert reeled == 2
    assert kernel.total_mass == pytest.approx(float(np.sum(kernel._masses_initial)), rel=1e-15)


@pytest.mark.parametrize("name", ["verlet", "rk4", "3d"])
def test_a_slack_sample_agrees_with_the_reference(name):
    kernel, reference, _ = _pair(CONFIGURATIONS[name])
    ours, theirs = kernel.advance(0.0, 0.01, _cost), reference.advance(0.0, 0.01, _cost)
    assert ours.slack and theirs.slack
    assert ours.cost == pytest.approx(theirs.cost, rel=RTOL)
    _assert_same_state(kernel, reference)


@pytest.mark.parametrize("name", ["verlet", "rk4", "3d"])
def test_recording_the_cost_does_not_change_the_state(name):
    model, _, hold = _pair(CONFIGURATIONS[name])
    rk4 = model.integrator == "rk4"
    args = (model._p, model._v, model.masses, model.dim, hold, model.max_step, 10, rk4, False)
    with_rigid = kernels.integrate(*args, True, model._kernel_constants)
    without = kernels.integrate(*args, False, model._kernel_constants)
    np.testing.assert_array_equal(with_rigid[0], without[0])
    np.testing.assert_array_equal(with_rigid[1], without[1])
    rigid = with_rigid[3]
    assert rigid.shape == (4, 40 if rk4 else 11) and without[3].shape == (4, 0)
    # the first quadrature node is the start state (and the last, for Verlet, the end state)
    np.testing.assert_allclose(rigid[:, 0], model.rigid_state(), rtol=1e-14)
    model._p, model._v = with_rigid[0], with_rigid[1]
    if not rk4:
        np.testing.assert_allclose(rigid[:, -1], model.rigid_state(), rtol=1e-14)
