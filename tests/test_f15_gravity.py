"""The plant's "jsbsim" gravity model against JSBSim's own gravity, rotation and curved Earth.

The independent truth is JSBSim itself: its gravitation (``accelerations/gravity-ft_sec2``) and
the gravity-and-Coriolis part of its velocity equation, recovered from its own derivatives as
u̇vw - F/m + ω × v (FGAccelerations: u̇vw = F/m - (ω + 2Ω) × v - Ω × (Ω × r) + g). Our plant
evaluates the same formulas in double precision at the same state, so they agree to rounding.
Then the trim and a 30 s hands-off flight from JSBSim's trim, where the default model drifts
away from JSBSim and the faithful one follows it.
"""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tether_env.physics import earth
from tether_env.physics.f15 import F15Params, F15Plant, euler_from_quaternion

jsbsim = pytest.importorskip("jsbsim")

from tether_env.envs.f15_jsbsim import JSBSimF15, load_f15, plant_state, trim_level  # noqa: E402

ALTITUDES_FT = (5_000.0, 20_000.0, 40_000.0)
ALTITUDE_FT, AIRSPEED_FPS = 20_000.0, 780.0  # the environment's flight condition
# Agreement to rounding: JSBSim's state reaches our quaternion through its Euler angles, and
# both sides subtract forces of ~1e4 lbf from derivatives, so 1e-9 ft/s² is ~1e3 ulps of 32.
ROUNDING_FPS2 = 1e-9


def _jsbsim_at(altitude_ft, latitude_rad):
    """JSBSim's f15 at a general state (bank, sideslip, rates, heading north-east), so that
    every component of gravity and of the Coriolis term is exercised."""
    fdm = load_f15()
    initial = {
        "ic/lat-geod-rad": latitude_rad, "ic/h-sl-ft": altitude_ft,
        "ic/phi-rad": 0.3, "ic/theta-rad": 0.05, "ic/psi-true-rad": 0.7,
        "ic/u-fps": 700.0, "ic/v-fps": 30.0, "ic/w-fps": 40.0,
        "ic/p-rad_sec": 0.1, "ic/q-rad_sec": 0.05, "ic/r-rad_sec": -0.02,
    }  # fmt: skip
    for name, value in initial.items():
        fdm[name] = value
    fdm.run_ic()
    return fdm


@pytest.mark.parametrize("latitude_deg", [0.0, 45.0])
@pytest.mark.parametrize("altitude_ft", ALTITUDES_FT)
def test_gravity_and_coriolis_match_jsbsims_velocity_equation(altitude_ft, latitude_deg):
    latitude = np.radians(latitude_deg)
    fdm = _jsbsim_at(altitude_ft, latitude)
    plant = F15Plant(F15Params(gravity_model="jsbsim", latitude_rad=latitude))
    x = plant_state(fdm, plant)
    # Off the equator JSBSim's h-sl-ft is not the geodetic height (0.2 ft apart at 40,000 ft and
    # 45 deg); gravity is a function of the geodetic one.
    x[2] = fdm["position/geod-alt-ft"]
    u = np.zeros(5)
    v, omega = x[3:6], x[10:13]
    mass = fdm["inertia/mass-slugs"]
    theirs = (
        np.array([fdm[f"accelerations/{c}dot-ft_sec2"] for c in "uvw"])
        - np.array([fdm[f"forces/fb{c}-total-lbs"] for c in "xyz"]) / mass
        + np.cross(omega, v)
    )
    ours = plant.f(x, u)[3:6] - plant.outputs(x, u)["specific_force"][0] + np.cross(omega, v)
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=ROUNDING_FPS2)
    # The Coriolis term is part of it: without it the equations would differ by > 0.05 ft/s².
    north, down = earth.earth_rate(latitude)
    q0, q1, q2, q3 = x[6:10]
    body_to_ned = Rotation.from_quat([q1, q2, q3, q0])
    coriolis = 2 * np.cross(body_to_ned.inv().apply([north, 0.0, down]), v)
    assert np.linalg.norm(coriolis) > 0.05


@pytest.mark.parametrize("altitude_ft", ALTITUDES_FT)
def test_gravitation_on_the_equator_is_jsbsims(altitude_ft):
    """On the equator the apparent gravity is radial: JSBSim's gravitation less the centripetal
    acceleration Ω² r of the point a + h from the Earth's axis."""
    fdm = _jsbsim_at(altitude_ft, 0.0)
    north, down = earth.apparent_gravity(altitude_ft, *earth.origin(0.0))
    radius = earth.SEMIMAJOR_FT + altitude_ft
    assert fdm["position/radius-to-vehicle-ft"] == pytest.approx(radius, rel=1e-15)
    expected = fdm["accelerations/gravity-ft_sec2"] - earth.EARTH_ROTATION_RAD_S**2 * radius
    assert down == pytest.approx(expected, rel=1e-14)
    assert north == 0.0


def test_jsbsim_gravity_puts_our_trim_onto_jsbsims():
    """JSBSim's own trim at the environment's flight condition: with JSBSim's gravity our trim
    lands on it to the precision of JSBSim's trim, where the constant g is 0.016 deg off."""
    fdm = trim_level(load_f15(), ALTITUDE_FT, airspeed_fps=AIRSPEED_FPS)
    jsbsim_alpha = fdm["aero/alpha-deg"]
    errors = {}
    for model in ("constant", "jsbsim"):
        trim = F15Plant(F15Params(gravity_model=model)).trim(ALTITUDE_FT, AIRSPEED_FPS)
        assert trim.success, trim.message
        errors[model] = np.degrees(trim.alpha) - jsbsim_alpha
    assert abs(errors["jsbsim"]) < 1e-3, errors
    assert abs(errors["constant"]) > 10 * abs(errors["jsbsim"]), errors


def test_transport_rate_turns_the_level_under_a_still_body():
    """Level flight north with no body rate on JSBSim's curved Earth: the pitch attitude against
    the local level grows at v / (M + h) (M the meridian radius), every other angle still."""
    plant = F15Plant(F15Params(gravity_model="jsbsim"))
    x, u = plant.level_state(ALTITUDE_FT, AIRSPEED_FPS, 0.04, -0.03, 0.7)
    dt = 1e-3
    x1 = x + dt * plant.f(x, u)
    roll, pitch, yaw = (np.array(a) - b for a, b in zip(
        euler_from_quaternion(x1[6:10]), euler_from_quaternion(x[6:10]), strict=True
    ))  # fmt: skip
    meridian, _, _ = earth.radii(0.0)
    assert pitch[0] / dt == pytest.approx(AIRSPEED_FPS / (meridian + ALTITUDE_FT), rel=1e-6)
    assert abs(roll[0]) < 1e-15 and abs(yaw[0]) < 1e-15


def test_jsbsim_gravity_is_complex_step_exact():
    """The J2 gravity, the Earth's rotation and the transport rate keep the plant analytic: the
    complex-step derivative of what they add to f (the difference from the constant-g plant,
    whose tables cancel) equals its central difference, and the kernels equal the reference."""
    params = F15Params(gravity_model="jsbsim", latitude_rad=0.7)
    kernel, reference = F15Plant(params), F15Plant(params, use_kernels=False)
    flat = F15Plant(use_kernels=False)
    x, u = kernel.level_state(ALTITUDE_FT, AIRSPEED_FPS, 0.04, -0.03, 0.7, heading=1.0)
    x[[4, 10, 11, 12]] = [20.0, 0.05, 0.02, -0.01]
    np.testing.assert_allclose(kernel.f(x, u), reference.f(x, u), rtol=1e-12, atol=1e-12)

    def earth_terms(z):
        return reference.f(z, u) - flat.f(z, u)

    step = 1e-30
    for i, h in ((2, 10.0), (3, 1e-2), (4, 1e-2), (7, 1e-5), (9, 1e-5)):  # h, u, v, q1, q3
        z = x.astype(complex)
        z[i] += 1j * step
        complex_step = earth_terms(z).imag / step
        plus, minus = x.copy(), x.copy()
        plus[i] += h
        minus[i] -= h
        central = (earth_terms(plus) - earth_terms(minus)) / (2 * h)
        assert np.any(complex_step != 0.0)
        np.testing.assert_allclose(complex_step, central, rtol=1e-6, atol=1e-12)


def _hands_off(params, duration):
    """RMS difference of pitch (deg), altitude (ft) and airspeed (ft/s) between our plant and
    JSBSim, both started at JSBSim's trim with its controls held for ``duration`` s."""
    plant = F15Plant(params)
    fdm = trim_level(load_f15(), ALTITUDE_FT, airspeed_fps=AIRSPEED_FPS)
    x = plant_state(fdm, plant)
    u = np.array([x[15], x[15], 0.0, 0.0, fdm["fcs/throttle-cmd-norm[0]"]])
    truth = JSBSimF15(plant, plant.trim(ALTITUDE_FT, AIRSPEED_FPS))
    truth.reset(x)
    errors = []
    for _ in range(round(duration / 0.02)):
        _, theirs = truth.advance(u, plant.nominal_parameters, 0.02)
        x, ours = plant.advance(x, u, dt=0.01, steps=2)
        errors.append([np.degrees(ours[7] - theirs[7]), ours[9] - theirs[9], ours[0] - theirs[0]])
    return np.sqrt(np.mean(np.square(errors), axis=0))


def test_faithful_plant_follows_jsbsim_hands_off():
    """30 s hands-off from JSBSim's trim. With the constant g our plant sinks (its gravity is
    0.15 ft/s² stronger) and drifts 30 ft from JSBSim; with JSBSim's Earth it stays within a
    few ft. Measured: pitch, altitude, airspeed RMS 0.19 deg, 32 ft, 1.1 ft/s against 0.018
    deg, 2.2 ft, 0.07 ft/s; asserted with a margin of 2."""
    default = _hands_off(F15Params(), 30.0)
    faithful = _hands_off(F15Params.jsbsim_faithful(), 30.0)
    message = (
        f"RMS pitch (deg), altitude (ft), airspeed (ft/s): default {default}, faithful {faithful}"
    )
    assert np.all(faithful < 0.2 * default), message
