"""International Standard Atmosphere (troposphere and lower stratosphere) in US customary units.

Altitudes are geometric (ft) and are converted to geopotential before the layer formulas, as
JSBSim does; at 20,000 ft the difference is 19 ft. Valid from sea level to 65,617 ft (20 km),
the top of the isothermal layer; above it the isothermal formula is extrapolated. Every function
is vectorised and accepts complex input (for complex-step Jacobians): layers are chosen on the
real part.
"""

import numpy as np

__all__ = [
    "EARTH_RADIUS_FT",
    "GAMMA",
    "R_AIR",
    "RHO0",
    "P0",
    "T0",
    "isa",
    "calibrated_to_true_airspeed",
]

EARTH_RADIUS_FT = 20_902_230.97  # 6,371 km, the radius behind the geopotential altitude
GAMMA = 1.4
R_AIR = 1716.557  # ft lbf / (slug R): 287.0531 J/(kg K), US Standard Atmosphere 1976
G0 = 32.174049  # ft/s^2
T0 = 518.67  # R
P0 = 2116.22  # lbf/ft^2
RHO0 = P0 / (R_AIR * T0)  # 0.0023769 slug/ft^3
_LAPSE = 0.00356616  # R/ft (6.5 K/km)
_TROPOPAUSE_FT = 36_089.24  # geopotential, 11 km
_T_TROPOPAUSE = T0 - _LAPSE * _TROPOPAUSE_FT
_P_TROPOPAUSE = P0 * (_T_TROPOPAUSE / T0) ** (G0 / (_LAPSE * R_AIR))


def isa(altitude_ft):
    """Standard-day temperature, pressure, density and speed of sound.

    Parameters
    ----------
    altitude_ft : array_like
        Geometric altitude above mean sea level, ft.

    Returns
    -------
    temperature_R, pressure_psf, density_slug_ft3, sound_speed_fps : ndarray
        Each of the shape of ``altitude_ft``.
    """
    h = np.asarray(altitude_ft)
    geopotential = EARTH_RADIUS_FT * h / (EARTH_RADIUS_FT + h)
    in_troposphere = np.real(geopotential) <= _TROPOPAUSE_FT
    if np.all(in_troposphere):  # the common case, in a third of the numpy calls
        temperature = T0 - _LAPSE * geopotential
        pressure = P0 * (temperature / T0) ** (G0 / (_LAPSE * R_AIR))
        return (
            temperature,
            pressure,
            pressure / (R_AIR * temperature),
            np.sqrt(GAMMA * R_AIR * temperature),
        )
    h_tropo = np.where(in_troposphere, geopotential, _TROPOPAUSE_FT)
    h_strato = np.where(in_troposphere, _TROPOPAUSE_FT, geopotential)
    temperature = T0 - _LAPSE * h_tropo
    pressure_tropo = P0 * (temperature / T0) ** (G0 / (_LAPSE * R_AIR))
    pressure = np.where(
        in_troposphere,
        pressure_tropo,
        _P_TROPOPAUSE * np.exp(-G0 * (h_strato - _TROPOPAUSE_FT) / (R_AIR * _T_TROPOPAUSE)),
    )
    density = pressure / (R_AIR * temperature)
    sound_speed = np.sqrt(GAMMA * R_AIR * temperature)
    return temperature, pressure, density, sound_speed


def calibrated_to_true_airspeed(cas_fps, altitude_ft):
    """True airspeed from calibrated airspeed (subsonic, compressible, standard day).

    The impact pressure of the calibrated airspeed at sea level is equated with the impact
    pressure at altitude (isentropic flow, valid below Mach 1).
    """
    _, pressure, density, _ = isa(altitude_ft)
    exponent = GAMMA / (GAMMA - 1.0)
    impact = P0 * (
        (1.0 + (GAMMA - 1.0) / 2.0 * (cas_fps / np.sqrt(GAMMA * R_AIR * T0)) ** 2) ** exponent - 1.0
    )
    return np.sqrt(
        2.0 * exponent * pressure / density * ((impact / pressure + 1.0) ** (1.0 / exponent) - 1.0)
    )
