"""Which sign of CLq JSBSim flies, and how much closer the JSBSim-faithful preset follows it.

A ±2° stabilator doublet (1 s each way) from level trim at 20,000 ft and 780 ft/s, flown by
JSBSim's own f15 and by our plant with either sign of CLq; q(t), α(t) and θ(t) compared over
6 s (the short period settles in ~2 s; the phugoid has barely started, so neither flight is
sensitive to its start). Both plants use JSBSim's gravity here, so that the sign is the only
difference between the two of ours.
"""

import numpy as np
import pytest

from tether_env.physics.f15 import F15Params, F15Plant

jsbsim = pytest.importorskip("jsbsim")

from tether_env.envs.f15_jsbsim import JSBSimF15, load_f15, plant_state, trim_level  # noqa: E402

ALTITUDE_FT, AIRSPEED_FPS = 20_000.0, 780.0
AMPLITUDE, HALF_PERIOD, DURATION, SAMPLE = np.radians(2.0), 1.0, 6.0, 0.02
_Q, _ALPHA, _PITCH = 4, 1, 7  # measurement columns


def _doublet(t):
    return AMPLITUDE if t < HALF_PERIOD else (-AMPLITUDE if t < 2 * HALF_PERIOD else 0.0)


def _rms_against_jsbsim(params, start="jsbsim"):
    """RMS difference (deg/s, deg, deg) of q, α, θ between our plant and JSBSim flying the
    doublet. ``start="jsbsim"``: both from JSBSim's trim (state and controls), the situation of
    a filter model run against JSBSim; ``"own"``: each from its own trim, compared as deviations
    from it (a pure response comparison)."""
    plant = F15Plant(params)
    trim = plant.trim(ALTITUDE_FT, AIRSPEED_FPS)
    assert trim.success, trim.message
    fdm = trim_level(load_f15(), ALTITUDE_FT, airspeed_fps=AIRSPEED_FPS)
    x_jsbsim = plant_state(fdm, plant)
    u_jsbsim = np.array([x_jsbsim[15], x_jsbsim[15], 0.0, 0.0, fdm["fcs/throttle-cmd-norm[0]"]])
    truth = JSBSimF15(plant, trim)
    _, y_jsbsim0 = truth.reset(x_jsbsim)
    x, u0 = (x_jsbsim, u_jsbsim) if start == "jsbsim" else (trim.x, trim.u)
    y0 = plant.h(x, u0)
    theirs, ours = [], []
    for k in range(round(DURATION / SAMPLE)):
        offset = np.array([1.0, 1.0, 0.0, 0.0, 0.0]) * _doublet(k * SAMPLE)
        _, y = truth.advance(u_jsbsim + offset, plant.nominal_parameters, SAMPLE)
        theirs.append(y - y_jsbsim0)
        x, y = plant.advance(x, u0 + offset, dt=0.01, steps=2)
        ours.append(y - y0)
    difference = (np.array(ours) - np.array(theirs))[:, [_Q, _ALPHA, _PITCH]]
    if start == "jsbsim":  # absolute values, the start being common
        difference += (y0 - y_jsbsim0)[[_Q, _ALPHA, _PITCH]]
    return np.degrees(np.sqrt(np.mean(difference**2, axis=0)))


@pytest.mark.parametrize("lag", [0.05, 0.005])
def test_jsbsim_flies_its_files_sign_of_clq(lag):
    """With the file's sign (-17.2) our response is closer to JSBSim's in q, α and θ than with
    the physical +17.2. Measured (deg/s, deg, deg): with our 0.05 s actuator lag, physical
    0.35, 0.12, 0.13 against 0.24, 0.08, 0.08; with a 0.005 s lag (JSBSim's actuators have none)
    0.19, 0.07, 0.09 against 0.06, 0.02, 0.02. Asserted: at least 25 % closer."""
    lags = (lag,) * 4
    physical = _rms_against_jsbsim(
        F15Params(gravity_model="jsbsim", actuator_time_constant=lags), start="own"
    )
    file_sign = _rms_against_jsbsim(F15Params.jsbsim_faithful(actuator_time_constant=lags), "own")
    message = f"RMS q, alpha, theta: physical sign {physical}, JSBSim's sign {file_sign}"
    assert np.all(file_sign < 0.75 * physical), message


def test_faithful_preset_follows_jsbsim_closer_than_the_default():
    """The doublet from JSBSim's trim: the preset (JSBSim's CLq and Earth) against the default
    (physical CLq, constant g). Measured (deg/s, deg, deg): default 0.35, 0.12, 0.13, preset
    0.24, 0.08, 0.08. Asserted: at least 25 % closer in each."""
    default = _rms_against_jsbsim(F15Params())
    faithful = _rms_against_jsbsim(F15Params.jsbsim_faithful())
    message = f"RMS q, alpha, theta: default {default}, JSBSim-faithful {faithful}"
    assert np.all(faithful < 0.75 * default), message
