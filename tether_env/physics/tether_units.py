"""Orbit constants and the nondimensional units of the tether models.

The platform flies a circular orbit of radius ``r0``; the units are the paper's (Williams):

* time: tau = omega t, so one orbit is 2 pi;
* length: L, the nominal deployed tether length (20 km), so Lambda = l / L;
* mass: m, the subsatellite mass (500 kg);
* force: m omega^2 L (12.80 N at the defaults), so the rigid model's u = T / (m omega^2 L).

:class:`TetherParameters` holds the physical data of a tethered system (the paper's values are
the defaults) and derives every nondimensional group the models use.
"""

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["MU_EARTH", "R_EARTH", "TetherParameters"]

MU_EARTH = 3.986004418e14
"""Earth's gravitational parameter GM [m^3 / s^2] (WGS-84)."""

R_EARTH = 6378.137e3
"""Earth's equatorial radius [m] (WGS-84)."""


@dataclass(frozen=True)
class TetherParameters:
    """Physical data of a platform-tether-subsatellite system, SI units.

    Parameters
    ----------
    altitude : float
        Altitude of the platform's circular orbit above the equatorial radius [m].
    length : float
        Nominal deployed tether length L, the length unit [m].
    subsatellite_mass : float
        Subsatellite mass m, the mass unit [kg].
    axial_stiffness : float
        Tether axial stiffness EA [N].
    linear_density : float
        Tether mass per unit length rho [kg/m].
    """

    altitude: float = 400e3
    length: float = 20e3
    subsatellite_mass: float = 500.0
    axial_stiffness: float = 60_000.0
    linear_density: float = 1e-3

    def __post_init__(self):
        for name in ("altitude", "length", "subsatellite_mass", "axial_stiffness"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        if not (math.isfinite(self.linear_density) and self.linear_density >= 0):
            raise ValueError(f"linear_density must be finite and >= 0, got {self.linear_density}")

    @property
    def orbit_radius(self) -> float:
        """Platform orbit radius r0 [m]."""
        return R_EARTH + self.altitude

    @property
    def orbit_rate(self) -> float:
        """Orbital angular rate omega [rad/s], the inverse time unit."""
        return math.sqrt(MU_EARTH / self.orbit_radius**3)

    @property
    def orbit_period(self) -> float:
        """Orbital period 2 pi / omega [s]."""
        return 2.0 * math.pi / self.orbit_rate

    @property
    def force_unit(self) -> float:
        """Force unit m omega^2 L [N]."""
        return self.subsatellite_mass * self.orbit_rate**2 * self.length

    @property
    def radius_ratio(self) -> float:
        """r0 / L: the platform's distance from the Earth's centre in length units."""
        return self.orbit_radius / self.length

    @property
    def stiffness_ratio(self) -> float:
        """EA / (m omega^2 L): the nondimensional axial stiffness."""
        return self.axial_stiffness / self.force_unit

    @property
    def mass_ratio(self) -> float:
        """rho L / m: tether mass at the nominal length over the subsatellite mass."""
        return self.linear_density * self.length / self.subsatellite_mass

    def tension_to_newtons(self, u):
        """Nondimensional tension u -> tension in newtons (vectorised)."""
        return np.asarray(u, dtype=float) * self.force_unit

    def tension_from_newtons(self, tension):
        """Tension in newtons -> nondimensional u (vectorised)."""
        return np.asarray(tension, dtype=float) / self.force_unit

    def seconds(self, tau):
        """Nondimensional time tau -> seconds (vectorised)."""
        return np.asarray(tau, dtype=float) / self.orbit_rate

    def metres(self, lam):
        """Nondimensional length Lambda -> metres (vectorised)."""
        return np.asarray(lam, dtype=float) * self.length
