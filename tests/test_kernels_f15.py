"""Compiled F-15 kernels against the numpy reference of the same plant (``use_kernels=False``).

The reference is the independent second method: the kernels are a scalar rewrite of it, so they
must agree to rounding on fixed inputs (1e-12 of each quantity's scale in the batch, since a
derivative that is nearly zero at trim carries the rounding of terms thousands of times larger),
a batch must equal its rows one by one bit for bit, and complex input must take the reference.
Runs also under ``NUMBA_DISABLE_JIT=1`` (the kernels as plain Python); batches are kept small.
"""

import numpy as np
import pytest

from tether_env.physics.f15 import NOMINAL_PARAMETERS, F15Params, F15Plant

pytest.importorskip("jsbsim")  # the aircraft data ships with the jsbsim package

RTOL = 1e-12
MISMATCHED = F15Params(
    clq_sign="jsbsim",
    mass_scale=1.1,
    inertia_scale=0.9,
    thrust_scale=0.95,
    coefficient_scale={"aero/coefficient/Cmalpha": 0.8, "aero/coefficient/CLDe": 1.2},
    actuator_time_constant=(0.04, 0.05, 0.06, 0.07),
    engine_time_constant=0.7,
    stabilator_arm_ft=7.0,
)


# JSBSim's Earth at the equator, where the environment's JSBSim truth starts (off it the Coriolis
# term leaves no wings-level trim; tests/test_f15_gravity.py checks a point at 0.7 rad).
PARAMETERS = {
    "default": F15Params(),
    "mismatched": MISMATCHED,
    "jsbsim_faithful": F15Params.jsbsim_faithful(),
}


@pytest.fixture(scope="module", params=list(PARAMETERS))
def plants(request):
    """(kernel plant, reference plant) built from the same parameters."""
    params = PARAMETERS[request.param]
    return F15Plant(params), F15Plant(params, use_kernels=False)


def _trims(plant):
    """Trim points across the envelope: both atmosphere layers, subsonic and supersonic."""
    points = []
    for altitude, speed in ((2_000.0, 450.0), (20_000.0, 780.0), (40_000.0, 1_000.0)):
        trim = plant.trim(altitude_ft=altitude, airspeed_fps=speed)
        assert trim.success, trim.message
        points.append((trim.x, trim.u))
    x, u = (np.array(a) for a in zip(*points, strict=True))
    return x, u, np.tile(NOMINAL_PARAMETERS, (len(x), 1))


def _random_rows(plant, rows, seed):
    """States, controls and fault parameters drawn across the envelope and the limits."""
    rng = np.random.default_rng(seed)
    x = np.zeros((rows, 19))
    x[:, 0:2] = rng.uniform(-5e4, 5e4, (rows, 2))
    x[:, 2] = rng.uniform(-500.0, 60_000.0, rows)  # below sea level to the stratosphere
    speed = rng.uniform(200.0, 1_900.0, rows)
    alpha, beta = rng.uniform(-0.3, 0.8, rows), rng.uniform(-0.3, 0.3, rows)
    x[:, 3] = speed * np.cos(alpha) * np.cos(beta)
    x[:, 4] = speed * np.sin(beta)
    x[:, 5] = speed * np.sin(alpha) * np.cos(beta)
    q = rng.normal(size=(rows, 4))
    x[:, 6:10] = q / np.linalg.norm(q, axis=1, keepdims=True)
    x[:, 10:13] = rng.uniform(-1.5, 1.5, (rows, 3))
    x[:, 13:15] = rng.uniform(0.0, 1.0, (rows, 2))
    x[:, 15:19] = rng.uniform(1.2 * plant.surface_min, 1.2 * plant.surface_max, (rows, 4))
    u = np.empty((rows, 5))
    u[:, :4] = rng.uniform(1.5 * plant.surface_min, 1.5 * plant.surface_max, (rows, 4))
    u[:, 4] = rng.uniform(-0.2, 1.2, rows)  # the throttle clips at both ends
    p = np.empty((rows, 10))
    p[:, 0:4] = rng.uniform(-0.2, 1.2, (rows, 4))  # k: reversed, locked, weakened, boosted
    p[:, 4:8] = rng.uniform(-0.2, 0.2, (rows, 4))
    p[:, 8] = rng.uniform(0.0, 0.5, rows)
    p[:, 9] = rng.uniform(-0.02, 0.02, rows)
    return x, u, p


def _assert_close(kernel, reference, scale):
    """Agreement to RTOL of each entry plus RTOL of a thousandth of its column's envelope
    ``scale``: an entry that nearly cancels (a derivative at trim) carries the rounding of its
    larger terms, which are of the size the column takes across the envelope."""
    kernel, reference = np.atleast_2d(kernel), np.atleast_2d(reference)
    assert kernel.shape == reference.shape
    tolerance = RTOL * (np.abs(reference) + 1e-3 * scale) + 1e-300
    np.testing.assert_array_less(np.abs(kernel - reference), tolerance)


@pytest.fixture(scope="module")
def scales(plants):
    """Largest magnitude of each column of each result over states across the envelope."""
    _, reference = plants
    x, u, p = _random_rows(reference, 64, seed=1)

    def column_max(a):
        return np.max(np.abs(np.atleast_2d(np.asarray(a).T).T), axis=0)

    out = {name: column_max(value) for name, value in reference.outputs(x, u, p).items()}
    out.update(
        f=column_max(reference.f(x, u, p)), x=column_max(x), h=column_max(reference.h(x, u, p))
    )
    return out


@pytest.fixture(scope="module", params=["trim", "random"])
def inputs(request, plants):
    kernel, _ = plants
    return _trims(kernel) if request.param == "trim" else _random_rows(kernel, 48, seed=5)


def test_the_plants_take_the_intended_paths(plants):
    kernel, reference = plants
    assert kernel.use_kernels and not reference.use_kernels
    assert kernel._kernel_rows(np.zeros(19), np.zeros(5), None) is not None
    assert kernel._kernel_rows(np.zeros(19, complex), np.zeros(5), None) is None
    assert reference._kernel_rows(np.zeros(19), np.zeros(5), None) is None


def test_derivative_agrees_with_the_reference(plants, inputs, scales):
    kernel, reference = plants
    _assert_close(kernel.f(*inputs), reference.f(*inputs), scales["f"])


def test_rk4_step_agrees_with_the_reference(plants, inputs, scales):
    kernel, reference = plants
    for dt in (0.01, 0.002):
        _assert_close(kernel.step(*inputs, dt=dt), reference.step(*inputs, dt=dt), scales["x"])


def test_measurements_and_outputs_agree_with_the_reference(plants, inputs, scales):
    kernel, reference = plants
    _assert_close(kernel.h(*inputs), reference.h(*inputs), scales["h"])
    ours, theirs = kernel.outputs(*inputs), reference.outputs(*inputs)
    assert ours.keys() == theirs.keys()
    for name in theirs:
        _assert_close(ours[name], theirs[name], scales[name])


def test_fused_advance_is_the_steps_then_the_measurement(plants, inputs, scales):
    kernel, reference = plants
    x, u, p = inputs
    fused_x, fused_y = kernel.advance(x, u, p, dt=0.01, steps=2)
    stepped = kernel.step(kernel.step(x, u, p, 0.01), u, p, 0.01)
    np.testing.assert_array_equal(fused_x, stepped)  # one call is the same computation
    np.testing.assert_array_equal(fused_y, kernel.h(stepped, u, p))
    ref_x, ref_y = reference.advance(x, u, p, dt=0.01, steps=2)
    _assert_close(fused_x, ref_x, scales["x"])
    _assert_close(fused_y, ref_y, scales["h"])
    x0, y0 = kernel.advance(x, u, p, steps=0)
    np.testing.assert_array_equal(x0, x)
    np.testing.assert_array_equal(y0, kernel.h(x, u, p))


def test_a_batch_equals_its_rows_bit_for_bit(plants):
    kernel, _ = plants
    x, u, p = _random_rows(kernel, 12, seed=8)
    batch = {
        "f": kernel.f(x, u, p),
        "step": kernel.step(x, u, p),
        "h": kernel.h(x, u, p),
        "advance": np.hstack(kernel.advance(x, u, p, steps=3)),
        "alpha_dot": kernel.outputs(x, u, p)["alpha_dot"],
    }
    for i in range(len(x)):
        one = (x[i], u[i], p[i])
        np.testing.assert_array_equal(batch["f"][i], kernel.f(*one))
        np.testing.assert_array_equal(batch["step"][i], kernel.step(*one))
        np.testing.assert_array_equal(batch["h"][i], kernel.h(*one))
        np.testing.assert_array_equal(batch["advance"][i], np.hstack(kernel.advance(*one, steps=3)))
        np.testing.assert_array_equal(batch["alpha_dot"][i], kernel.outputs(*one)["alpha_dot"][0])


def test_one_row_of_controls_and_parameters_serves_every_state(plants):
    kernel, _ = plants
    x, u, p = _random_rows(kernel, 6, seed=9)
    np.testing.assert_array_equal(
        kernel.f(x, u[0], p[0]), kernel.f(x, np.tile(u[0], (6, 1)), np.tile(p[0], (6, 1)))
    )
    np.testing.assert_array_equal(kernel.step(x, u[0]), kernel.step(x, u[0], NOMINAL_PARAMETERS))


def test_complex_input_runs_the_reference(plants):
    kernel, reference = plants
    x, u, p = _trims(kernel)
    dx = np.zeros_like(x)
    dx[:, 5] = 1e-20  # complex step in w
    for plant_method in ("f", "step", "h"):
        ours = getattr(kernel, plant_method)(x + 1j * dx, u, p)
        theirs = getattr(reference, plant_method)(x + 1j * dx, u, p)
        assert np.iscomplexobj(ours)
        np.testing.assert_array_equal(ours, theirs)
    # the complex path differentiates the function the kernel evaluates
    complex_step = kernel.f(x + 1j * dx, u, p).imag / 1e-20
    h = np.zeros_like(x)
    h[:, 5] = 1e-3
    central = (kernel.f(x + h, u, p) - kernel.f(x - h, u, p)) / 2e-3
    np.testing.assert_allclose(central, complex_step, rtol=1e-5, atol=1e-9)


def test_degenerate_states_give_nan_like_the_reference_not_an_exception(plants, scales):
    kernel, reference = plants
    x, u, p = _trims(kernel)
    x[0, 3:6] = 0.0  # no airspeed: alpha, beta and the rates per speed are undefined
    with np.errstate(all="ignore"):
        ours, theirs = kernel.f(x, u, p), reference.f(x, u, p)
    np.testing.assert_array_equal(np.isnan(ours), np.isnan(theirs))
    assert np.isnan(ours[0]).any()
    _assert_close(ours[1:], theirs[1:], scales["f"])


def test_bad_shapes_are_rejected():
    plant = F15Plant()
    with pytest.raises(ValueError):
        plant.f(np.zeros((3, 18)), np.zeros(5))
    with pytest.raises(ValueError):
        plant.f(np.zeros((3, 19)), np.zeros((2, 5)))
    with pytest.raises(ValueError):
        plant.advance(np.zeros(19), np.zeros(5), steps=-1)
