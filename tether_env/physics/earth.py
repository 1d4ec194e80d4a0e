"""JSBSim's rotating WGS84 Earth, seen from a local origin at a given geodetic latitude.

JSBSim's ``FGInertial`` (gravity model ``WGS84``, its default) computes the gravitation of an
oblate Earth to the J2 term at the aircraft's Earth-centred position r,

    g = -(GM / r²) [(1 + k (1 - 5 s²)) X/r,  (1 + k (1 - 5 s²)) Y/r,  (1 + k (3 - 5 s²)) Z/r],

with k = 1.5 J2 (a / r)², s = Z / r the sine of the geocentric latitude, a the equatorial
radius; and it integrates the body velocity relative to the rotating Earth, so the centripetal
acceleration -Ω × (Ω × r) and the Coriolis acceleration -2 Ω × v enter the velocity equation.
Its Euler angles are taken against the local level, which turns as the aircraft flies over the
curved Earth at the transport rate ρ = (v_E / (N + h), -v_N / (M + h), -v_E tan φ / (N + h))
(north, east, down; M and N the meridian and prime-vertical radii of curvature).

Our plant keeps the latitude φ of its origin and moves only in height (30 s at 780 ft/s
northwards move the latitude by 1.1e-3 rad, the gravity by less than 2e-4 ft/s²): the point at
geodetic latitude φ, longitude 0 and height h lies at X = (N + h) cos φ, Z = (N (1 - e²) + h)
sin φ.
:func:`apparent_gravity` is the gravitation plus the centripetal term there, in the local
north-east-down axes (east is zero by symmetry); :func:`earth_rate` is Ω and
:func:`transport_rate` ρ in the same axes. The per-state functions are written with arithmetic
only, so that the numpy reference of the plant evaluates them on complex arrays (complex-step
Jacobians) and the compiled kernels on floats, from this one source.
"""

import math

__all__ = [
    "EARTH_ROTATION_RAD_S",
    "GM_FT3_S2",
    "J2",
    "SEMIMAJOR_FT",
    "SEMIMINOR_FT",
    "apparent_gravity",
    "earth_rate",
    "origin",
    "radii",
    "transport_rate",
]

# The defaults of JSBSim's FGInertial (Earth): WGS84 values in ft and s.
GM_FT3_S2 = 14.0764417572e15
J2 = 1.08262982e-3
SEMIMAJOR_FT = 20925646.32546
SEMIMINOR_FT = 20855486.5951
EARTH_ROTATION_RAD_S = 7.292115e-5
_E2 = 1.0 - (SEMIMINOR_FT / SEMIMAJOR_FT) ** 2


def origin(latitude_rad: float) -> tuple[float, float, float, float]:
    """(X0, Z0, cos φ, sin φ): the sea-level point at geodetic latitude φ (longitude 0) in
    Earth-centred axes (ft), and the direction cosines that :func:`apparent_gravity` takes."""
    cos_lat, sin_lat = math.cos(latitude_rad), math.sin(latitude_rad)
    normal_radius = SEMIMAJOR_FT / math.sqrt(1.0 - _E2 * sin_lat * sin_lat)
    return normal_radius * cos_lat, normal_radius * (1.0 - _E2) * sin_lat, cos_lat, sin_lat


def apparent_gravity(altitude, x0, z0, cos_lat, sin_lat):
    """North and down components (ft/s²) of JSBSim's J2 gravitation plus the centripetal
    acceleration of the Earth's rotation, at height ``altitude`` (ft) above the origin
    (x0, z0, cos_lat, sin_lat) of :func:`origin`. Scalars or arrays, real or complex."""
    x = x0 + altitude * cos_lat
    z = z0 + altitude * sin_lat
    r2 = x * x + z * z
    r = r2**0.5
    oblate = 1.5 * J2 * SEMIMAJOR_FT * SEMIMAJOR_FT / r2
    sin2 = z * z / r2
    scale = GM_FT3_S2 / (r2 * r)
    gx = (
        EARTH_ROTATION_RAD_S * EARTH_ROTATION_RAD_S * x
        - scale * (1.0 + oblate * (1.0 - 5.0 * sin2)) * x
    )
    gz = -scale * (1.0 + oblate * (3.0 - 5.0 * sin2)) * z
    return cos_lat * gz - sin_lat * gx, -(cos_lat * gx + sin_lat * gz)


def radii(latitude_rad: float) -> tuple[float, float, float]:
    """(M, N, tan φ): the meridian and prime-vertical radii of curvature (ft) at geodetic
    latitude φ, and tan φ, the constants :func:`transport_rate` takes."""
    sin_lat = math.sin(latitude_rad)
    w2 = 1.0 - _E2 * sin_lat * sin_lat
    normal_radius = SEMIMAJOR_FT / math.sqrt(w2)
    return normal_radius * (1.0 - _E2) / w2, normal_radius, math.tan(latitude_rad)


def transport_rate(v_north, v_east, altitude, meridian, normal, tan_lat):
    """North, east and down components (rad/s) of the rate at which the local level turns
    under an aircraft moving at (v_north, v_east) (ft/s) at height ``altitude`` (ft), with the
    constants (meridian, normal, tan_lat) of :func:`radii`. Scalars or arrays, real or
    complex."""
    east_rate = v_east / (normal + altitude)
    return east_rate, -v_north / (meridian + altitude), -east_rate * tan_lat


def earth_rate(latitude_rad: float) -> tuple[float, float]:
    """North and down components (rad/s) of the Earth's rotation at geodetic latitude φ."""
    return EARTH_ROTATION_RAD_S * math.cos(latitude_rad), -EARTH_ROTATION_RAD_S * math.sin(
        latitude_rad
    )
