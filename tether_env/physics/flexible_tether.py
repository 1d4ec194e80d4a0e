"""Lumped-mass flexible tether under tension control: the truth model of the retrieval task.

Orbital (Hill) frame at the platform, nondimensional (see :mod:`tether_units`): x radial (up),
y along track, z orbit normal, rotating at the orbital rate (1 in these units). The platform
is on an unperturbed circular orbit at the origin. The tether is ``n_beads`` material beads,
ordered from the deployer out; the last is the subsatellite:

* bead masses: interior rho Delta, subsatellite m + rho Delta / 2 (Delta = L / n);
* between consecutive beads an elastic segment of rest length Delta carries the tension
  T = max(EA eps + c eps', 0) while stretched (eps > 0) and nothing when slack;
* between the deployer and the first bead, an ideal massless element carries exactly the
  commanded tension T_c = max(u, 0) (a tension-controlled reel);
* when the first bead comes within ``capture_fraction * Delta`` of the deployer it is reeled in:
  removed, its mass added to ``reeled_mass`` (so remaining + reeled mass is exactly constant);
* gravity is exact central gravity relative to the platform, written without cancellation
  (with delta = (2 R x + |r|^2) / R^2 and g = -expm1(-1.5 log1p(delta)):
  x'' = 2 y' + (R + x) g, y'' = -2 x' + y g, z'' = -z (1 - g)), or the linearised Hill form
  (x'' = 2 y' + 3 x, y'' = -2 x', z'' = -z) with ``gravity="hill"``, under which the model
  converges to the rigid rod of eq. (28) as EA -> inf and rho -> 0;
* in-plane by default, 3-D with ``three_dimensional=True``.

Integration is fixed-step and explicit, each step one vectorised numpy pass over all beads. The
bead modes are a stiff discretisation artefact: the highest, ~2 sqrt(EA / (rho Delta^2)), is
about 3,200 orbital rates at 5 beads (axial waves cross 20 km in 2.6 s, far inside a sample)
and grows in proportion to the bead count. It is computed from the bead chain at construction
and sets the step, ``step_factor * limit / omega_max``, where ``limit`` is the method's
stability bound on the imaginary axis:

* ``integrator="verlet"`` (default): velocity Verlet, the velocity-dependent forces (Coriolis,
  damping) taken at a predicted velocity; second order, one force evaluation per step,
  limit 2 (21 steps per 0.01 sample at 5 beads and the default ``step_factor=0.8``);
* ``integrator="rk4"``: fourth order, four evaluations per step, limit 2 sqrt(2) (15 steps, so
  2.8x the cost of Verlet); use it, or a smaller ``step_factor``, where accuracy matters more
  than speed.

By default :meth:`FlexibleTether.advance` runs the compiled integrator loop of
:mod:`tether_env.physics.flexible_tether_kernels` (numba); ``use_kernels=False`` runs the numpy
reference below, which the kernel reproduces to a few units in the last place. The reference's
cost is numpy's per-call overhead (~20-30 us per force evaluation at 5 beads, almost flat
in the bead count), so the in-plane coordinates are held as complex numbers x + i y (a norm,
a projection and the Coriolis term are then one call each) and, in 3-D, the out-of-plane
coordinate as a real block packed behind them in the same vector. Implicit methods would allow
longer steps but lose here: they restart every control sample, and slack segments and bead
capture are kinks.
"""

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from tether_env.physics import flexible_tether_kernels as kernels
from tether_env.physics.tether_units import TetherParameters

__all__ = ["FlexibleTether", "SampleResult", "rigid_equivalent"]


STABILITY_LIMITS = {"verlet": 2.0, "rk4": 2.0 * math.sqrt(2.0)}
"""Largest |h omega| of a stable undamped oscillation for each integrator."""


@dataclass(frozen=True)
class SampleResult:
    """Outcome of :meth:`FlexibleTether.advance` over one control sample.

    Attributes
    ----------
    cost : float
        Integral of the state cost over the sample on the rigid-equivalent state.
    slack : bool
        An elastic segment is slack at the end of the sample, or the commanded tension is 0.
    beads_reeled : int
        Beads taken in by the deployer during the sample.
    substeps : int
        Integration steps taken.
    tip_tension : float
        Tension of the segment at the subsatellite at the end of the sample (the reel tension
        when no elastic segment is left).
    """

    cost: float
    slack: bool
    beads_reeled: int
    substeps: int
    tip_tension: float


def rigid_equivalent(position, velocity):
    """(theta, theta', Lambda, Lambda') of points relative to the platform, arrays (..., d).

    theta = atan2(y, x) is the in-plane angle from the local vertical (positive along track),
    theta' = (x y' - y x') / (x^2 + y^2), Lambda = |r|, Lambda' = r . r' / |r|. Alternatives
    (Lambda as the deployed length, theta from the first segment's direction) differ from
    these by the tether's stretch and bow; range and line of sight to the subsatellite are what
    a controller can measure, so they are the map.
    """
    x, y = position[..., 0], position[..., 1]
    vx, vy = velocity[..., 0], velocity[..., 1]
    r = np.sqrt(np.sum(position * position, axis=-1))
    return (
        np.arctan2(y, x),
        (x * vy - y * vx) / (x * x + y * y),
        r,
        np.sum(position * velocity, axis=-1) / r,
    )


class FlexibleTether:
    """Lumped-mass tether with a tension-controlled deployer (see the module docstring).

    Nodes are numbered from the deployer (node 0, fixed at the origin) out; the last node is
    the subsatellite. :attr:`positions` and :attr:`velocities` are (n_beads + 1, d) arrays of
    the nodes; :attr:`masses` (n_beads,) the deployed beads' masses; :attr:`reeled_mass` what
    the deployer has taken in.

    Parameters
    ----------
    parameters : TetherParameters or None
        Physical data (the paper's by default: EA = 60 kN, 1 kg/km, 500 kg, 20 km, 400 km).
    n_beads : int
        Material beads including the subsatellite (default 5).
    gravity : {"exact", "hill"}
    damping_ratio : float
        Kelvin-Voigt damping set so that the highest bead mode has this damping ratio
        (default 0.05; 0 for the conservative model).
    integrator : {"verlet", "rk4"}
    step_factor : float
        Step as a fraction of the integrator's stability limit (default 0.8).
    capture_fraction : float
        A bead closer than this fraction of Delta to the deployer is reeled in (default 0.1).
    three_dimensional : bool
        Beads move in 3-D (default in-plane).
    use_kernels : bool
        Integrate with the compiled kernel (default); False runs the numpy reference.
    """

    def __init__(
        self,
        parameters: TetherParameters | None = None,
        n_beads: int = 5,
        gravity: str = "exact",
        damping_ratio: float = 0.05,
        integrator: str = "verlet",
        step_factor: float = 0.8,
        capture_fraction: float = 0.1,
        three_dimensional: bool = False,
        use_kernels: bool = True,
    ):
        if n_beads < 1:
            raise ValueError(f"n_beads must be >= 1, got {n_beads}")
        if gravity not in ("exact", "hill"):
            raise ValueError(f"gravity must be 'exact' or 'hill', got {gravity!r}")
        if integrator not in STABILITY_LIMITS:
            raise ValueError(f"integrator must be one of {list(STABILITY_LIMITS)}")
        if not 0 < step_factor <= 1:
            raise ValueError(f"step_factor must be in (0, 1], got {step_factor}")
        if damping_ratio < 0 or not 0 < capture_fraction < 1:
            raise ValueError("need damping_ratio >= 0 and 0 < capture_fraction < 1")
        self.parameters = TetherParameters() if parameters is None else parameters
        self.n_beads_initial = int(n_beads)
        self.gravity = gravity
        self.integrator = integrator
        self.dim = 3 if three_dimensional else 2
        self.radius = self.parameters.radius_ratio
        self.stiffness = self.parameters.stiffness_ratio
        self.density = self.parameters.mass_ratio  # per unit nondimensional length
        self.rest_length = 1.0 / n_beads
        self.capture_radius = capture_fraction * self.rest_length
        bead = self.density * self.rest_length
        self._masses_initial = np.full(n_beads, bead)
        self._masses_initial[-1] = 1.0 + 0.5 * bead
        self.highest_mode = self._highest_mode_frequency()
        self.damping = 2.0 * damping_ratio * self.stiffness / self.highest_mode
        self.max_step = step_factor * STABILITY_LIMITS[integrator] / self.highest_mode
        self._inverse_radius_squared = 1.0 / self.radius**2
        self._two_over_radius = 2.0 / self.radius
        self.use_kernels = bool(use_kernels)
        self._kernel_constants = kernels.pack_parameters(self)
        self._weights_key, self._weights = None, None
        self.reset_equilibrium(1.0)

    def _highest_mode_frequency(self) -> float:
        """Highest axial frequency of the free bead chain (springs EA / Delta)."""
        n = self.n_beads_initial
        if n == 1:
            # no elastic segment, so no stiffness: a step of ~2e-3 keeps the second-order
            # Verlet error near 1e-7 at the orbital time scale
            return 1000.0
        k = self.stiffness / self.rest_length
        stiffness = np.zeros((n, n))
        for i in range(n - 1):
            stiffness[i : i + 2, i : i + 2] += k * np.array([[1.0, -1.0], [-1.0, 1.0]])
        inv_sqrt_m = 1.0 / np.sqrt(self._masses_initial)
        modes = np.linalg.eigvalsh(stiffness * np.outer(inv_sqrt_m, inv_sqrt_m))
        return float(np.sqrt(modes[-1]))

    def _set_beads(self, masses: np.ndarray) -> None:
        """Deployed bead masses and the per-element constants (element 0 is the reel)."""
        self.masses = masses
        n = masses.size
        self._nodes = n + 1
        self._inverse_mass = 1.0 / masses
        self._element_stiffness = np.full(n, self.stiffness)
        self._element_damping = np.full(n, self.damping)
        self._element_rest = np.full(n, self.rest_length)
        self._element_scale = np.full(n, self.rest_length)
        self._element_stiffness[0] = self._element_damping[0] = self._element_rest[0] = 0.0
        self._element_scale[0] = 1.0
        self._pull = np.zeros(n + 1, dtype=complex)
        self._pull_z = np.zeros(n + 1)

    # ---- packed state -------------------------------------------------------------------------
    def pack(self, positions: np.ndarray) -> np.ndarray:
        """Node array (n_beads + 1, d) -> packed complex vector [x + i y, (z)]."""
        packed = positions[:, 0] + 1j * positions[:, 1]
        return packed if self.dim == 2 else np.concatenate([packed, positions[:, 2]])

    def unpack(self, packed: np.ndarray) -> np.ndarray:
        """Packed complex vector -> node array (n_beads + 1, d) (inverse of :meth:`pack`)."""
        n = packed.size if self.dim == 2 else packed.size // 2
        xy = packed[:n]
        columns = [xy.real, xy.imag] + ([packed[n:].real] if self.dim == 3 else [])
        return np.column_stack(columns)

    @property
    def positions(self) -> np.ndarray:
        """Node positions (n_beads + 1, d); row 0 is the deployer (a copy)."""
        return self.unpack(self._p)

    @property
    def velocities(self) -> np.ndarray:
        """Node velocities (n_beads + 1, d) (a copy)."""
        return self.unpack(self._v)

    def set_state(self, positions: np.ndarray, velocities: np.ndarray) -> None:
        """Set node positions and velocities, arrays (n_beads + 1, d) with row 0 zero."""
        shape = (self.n_beads + 1, self.dim)
        positions, velocities = np.asarray(positions, float), np.asarray(velocities, float)
        if positions.shape != shape or velocities.shape != shape:
            raise ValueError(f"positions and velocities must have shape {shape}")
        if np.any(positions[0] != 0.0) or np.any(velocities[0] != 0.0):
            raise ValueError("node 0 is the deployer: its position and velocity must be zero")
        self._p, self._v = self.pack(positions), self.pack(velocities)

    # ---- derived quantities -------------------------------------------------------------------
    @property
    def n_beads(self) -> int:
        """Beads still deployed (the subsatellite included)."""
        return self.masses.size

    @property
    def total_mass(self) -> float:
        """Deployed plus reeled-in mass (constant)."""
        return float(self.masses.sum()) + self.reeled_mass

    def _first_bead(self) -> tuple[complex, complex, float, float]:
        """Packed (xy, v_xy, z, v_z) of the bead next to the deployer."""
        p, v, nodes = self._p, self._v, self._nodes
        if self.dim == 2:
            return p[1], v[1], 0.0, 0.0
        return p[1], v[1], p[nodes + 1].real, v[nodes + 1].real

    @property
    def deployed_length(self) -> float:
        """Unstretched deployed length: the reel element's length plus the rest lengths."""
        xy, _, z, _ = self._first_bead()
        return math.sqrt(abs(xy) ** 2 + z * z) + self.rest_length * (self.n_beads - 1)

    @property
    def reel_rate(self) -> float:
        """Rate of change of :attr:`deployed_length` (what the reel's encoder reads)."""
        xy, vxy, z, vz = self._first_bead()
        return ((xy.conjugate() * vxy).real + z * vz) / math.sqrt(abs(xy) ** 2 + z * z)

    def rigid_state(self) -> tuple[float, float, float, float]:
        """(theta, theta', Lambda, Lambda') of the subsatellite (see :func:`rigid_equivalent`)."""
        tip = self._nodes - 1
        xy, vxy = complex(self._p[tip]), complex(self._v[tip])
        z, vz = (self._p[-1].real, self._v[-1].real) if self.dim == 3 else (0.0, 0.0)
        planar2 = xy.real * xy.real + xy.imag * xy.imag
        radius = math.sqrt(planar2 + z * z)
        cross = xy.conjugate() * vxy  # (x x' + y y') + i (x y' - y x')
        return (
            math.atan2(xy.imag, xy.real),
            cross.imag / planar2,
            radius,
            (cross.real + z * vz) / radius,
        )

    def _unpack_points(self, packed: np.ndarray) -> np.ndarray:
        """(..., 2) packed (xy, z) entries of single nodes -> (..., d) coordinates."""
        xy = packed[..., 0]
        columns = [xy.real, xy.imag] + ([packed[..., 1].real] if self.dim == 3 else [])
        return np.stack(columns, axis=-1)

    def segment_tensions(self) -> np.ndarray:
        """Tensions of the elastic segments from the deployer out, shape (n_beads - 1,)."""
        p, v, nodes = self._p, self._v, self._nodes
        if self.use_kernels:
            return kernels.segment_tensions(p, v, nodes, self.dim, self._kernel_constants)
        e, w = p[2:nodes] - p[1 : nodes - 1], v[2:nodes] - v[1 : nodes - 1]
        stretch_rate = (e.conjugate() * w).real
        length2 = (e * e.conjugate()).real
        if self.dim == 3:
            ez = (p[nodes + 2 :] - p[nodes + 1 : -1]).real
            stretch_rate += ez * (v[nodes + 2 :] - v[nodes + 1 : -1]).real
            length2 += ez * ez
        length = np.sqrt(length2)
        strain = length / self.rest_length - 1.0
        strain_rate = stretch_rate / (length * self.rest_length)
        tension = self.stiffness * strain + self.damping * strain_rate
        return np.maximum(tension, 0.0) * (strain > 0.0)

    def _specific_force(self, x):
        """Outward gravity-gradient plus centrifugal force per unit mass on the local vertical."""
        if self.gravity == "hill":
            return 3.0 * x
        delta = (2.0 * self.radius * x + x * x) / self.radius**2
        return (self.radius + x) * -np.expm1(-1.5 * np.log1p(delta))

    def deployed_beads(self, length: float) -> int:
        """Beads out at unstretched deployed ``length``: as many as fit with the reel element
        longer than the capture radius (all ``n_beads`` at the nominal length)."""
        count = math.ceil((length - self.capture_radius) / self.rest_length - 1e-12)
        return min(self.n_beads_initial, max(1, count))

    def equilibrium(self, length: float) -> tuple[np.ndarray, np.ndarray, float]:
        """Static equilibrium along the local vertical at unstretched deployed ``length``.

        Fixed-point iteration from the tip down: each element carries the outward force of
        everything beyond it and is stretched by that tension (the reel element as the
        material tether it pays out would be). Returns (heights of the deployed beads, element
        tensions from the deployer out, the hold tension u_eq at the deployer).
        """
        if not length > 0:
            raise ValueError(f"length must be > 0, got {length}")
        n = self.deployed_beads(length)
        masses = self._masses_initial[-n:]
        rest = np.full(n, self.rest_length)
        rest[0] = length - self.rest_length * (n - 1)
        heights = np.cumsum(rest)
        for _ in range(100):
            outward = masses * self._specific_force(heights)
            tension = np.cumsum(outward[::-1])[::-1]
            new = np.cumsum(rest * (1.0 + tension / self.stiffness))
            converged = np.max(np.abs(new - heights)) < 1e-15
            heights = new
            if converged:
                break
        return heights, tension, float(tension[0])

    def reset_equilibrium(
        self, length: float, theta: float = 0.0, rate: float = 0.0, length_rate: float = 0.0
    ) -> float:
        """Place the tether at the static equilibrium of :meth:`equilibrium`, rotated by
        ``theta`` in the orbital plane and moving as a rod of varying length would at
        (theta', Lambda'); beads that do not fit are counted as reeled in. Returns the hold
        tension u_eq."""
        heights, _, hold = self.equilibrium(length)
        n = heights.size
        self._set_beads(self._masses_initial[-n:].copy())
        self.reeled_mass = (
            float(self._masses_initial[:-n].sum()) if n < self.n_beads_initial else 0.0
        )
        direction = np.exp(1j * theta)
        radii = np.concatenate(([0.0], heights))
        self._p = radii * direction
        self._v = radii * direction * (length_rate / heights[-1] + 1j * rate)
        if self.dim == 3:
            self._p = np.concatenate([self._p, np.zeros(n + 1)])
            self._v = np.concatenate([self._v, np.zeros(n + 1)])
        return hold

    # ---- dynamics -----------------------------------------------------------------------------
    def accelerations(self, positions: np.ndarray, velocities: np.ndarray, tension: float):
        """Node accelerations (n_beads + 1, d) (row 0, the deployer, is zero) at node arrays
        ``positions``, ``velocities`` and reel tension ``tension`` >= 0."""
        p, v = self.pack(positions), self.pack(velocities)
        if self.use_kernels:
            packed = kernels.accelerations(
                p,
                v,
                self.masses,
                self.dim,
                float(tension),
                self.gravity == "hill",
                self._kernel_constants,
            )
        else:
            packed = self._accelerations(p, v, tension)
        return self.unpack(packed)

    def _accelerations(self, p: np.ndarray, v: np.ndarray, tension: float) -> np.ndarray:
        """:meth:`accelerations` on packed state vectors (see :meth:`pack`)."""
        nodes = self._nodes
        xy, vxy = p[:nodes], v[:nodes]
        e = xy[1:] - xy[:-1]
        w = vxy[1:] - vxy[:-1]
        if self.dim == 3:
            ez = (p[nodes + 1 :] - p[nodes:-1]).real
            wz = (v[nodes + 1 :] - v[nodes:-1]).real
            length = np.sqrt((e * e.conjugate()).real + ez * ez)
            speed = (e.conjugate() * w).real + ez * wz
        else:
            length = np.abs(e)
            speed = (e.conjugate() * w).real
        stretch = length - self._element_rest
        speed /= length
        force = self._element_stiffness * stretch
        force += self._element_damping * speed
        np.maximum(force, 0.0, out=force)
        force *= stretch > 0.0
        force[0] = tension
        length *= self._element_scale
        force /= length  # tension / length, so that the pull is force * e
        pull = self._pull
        np.multiply(force, e, out=pull[:-1])
        beads = xy[1:]
        acc = np.empty_like(p)
        acc[0] = 0.0
        bead_acc = acc[1:nodes]
        np.subtract(pull[1:], pull[:-1], out=bead_acc)
        bead_acc *= self._inverse_mass
        bead_acc -= 2j * vxy[1:]  # Coriolis: (2 y', -2 x')
        if self.dim == 3:
            z = p[nodes + 1 :].real
            pull_z = self._pull_z
            np.multiply(force, ez, out=pull_z[:-1])
            acc[nodes] = 0.0
            z_acc = (pull_z[1:] - pull_z[:-1]) * self._inverse_mass - z
        if self.gravity == "hill":
            bead_acc += 3.0 * beads.real
        else:
            r2 = (beads * beads.conjugate()).real
            if self.dim == 3:
                r2 += z * z
            delta = r2 * self._inverse_radius_squared
            delta += self._two_over_radius * beads.real
            g = np.expm1(np.log1p(delta) * -1.5)  # = -(1 - (1 + delta)^-1.5)
            bead_acc -= (beads + self.radius) * g
            if self.dim == 3:
                z_acc -= z * g
        if self.dim == 3:
            acc[nodes + 1 :] = z_acc
        return acc

    def _capture(self, p: np.ndarray, v: np.ndarray):
        """Reel in the first bead if it is within the capture radius (never the subsatellite)."""
        nodes = self._nodes
        if nodes > 2:
            distance2 = (p[1] * p[1].conjugate()).real
            if self.dim == 3:
                distance2 += p[nodes + 1].real ** 2
            if distance2 < self.capture_radius**2:
                self.reeled_mass += float(self.masses[0])
                drop = [1] if self.dim == 2 else [1, nodes + 1]
                self._set_beads(self.masses[1:].copy())
                return np.delete(p, drop), np.delete(v, drop), True
        return p, v, False

    def advance(self, u: float, dt: float, state_cost: Callable | None = None) -> SampleResult:
        """Advance by ``dt`` at commanded tension ``u`` (held; a negative u is taken as 0).

        ``state_cost(theta, rate, lam, lam_rate)`` (vectorised) is integrated over the sample
        on the subsatellite's rigid-equivalent state, with the integrator's own quadrature
        (trapezoid on the Verlet nodes; the RK4 stage weights, i.e. RK4 on the state augmented
        by the cost integral), so the cost is as accurate as the state.
        """
        tension = max(float(u), 0.0)
        steps = max(1, math.ceil(dt / self.max_step - 1e-9))
        h = dt / steps
        cost = 0.0
        if self.use_kernels:
            rigid, reeled = self._integrate_compiled(tension, h, steps, state_cost is not None)
            if state_cost is not None:
                cost = float(state_cost(*rigid) @ self._quadrature_weights(h, steps))
        else:
            run = self._verlet if self.integrator == "verlet" else self._rk4
            samples = 4 * steps if self.integrator == "rk4" else steps + 1
            tips = np.empty((samples, 4), dtype=complex) if state_cost is not None else None
            weights, reeled = run(tension, h, steps, tips)
            if tips is not None:
                position = self._unpack_points(tips[:, :2])
                velocity = self._unpack_points(tips[:, 2:])
                cost = float(state_cost(*rigid_equivalent(position, velocity)) @ weights)
        tensions = self.segment_tensions()
        slack = tension == 0.0 or bool((tensions == 0.0).any())
        tip_tension = float(tensions[-1]) if tensions.size else tension
        return SampleResult(cost, slack, reeled, steps, tip_tension)

    def _quadrature_weights(self, h: float, steps: int) -> np.ndarray:
        """Weights of the cost quadrature on the recorded nodes (as the reference builds them),
        kept for the last (h, steps): a run of samples of one length reuses them."""
        if self._weights_key != (h, steps):
            if self.integrator == "rk4":
                weights = np.tile(np.array([1.0, 2.0, 2.0, 1.0]) * (h / 6.0), steps)
            else:
                weights = np.full(steps + 1, h)
                weights[[0, -1]] = 0.5 * h
            self._weights_key, self._weights = (h, steps), weights
        return self._weights

    def _integrate_compiled(self, tension: float, h: float, steps: int, record: bool):
        """Run the compiled loop, then book the beads it reeled in as :meth:`_capture` does.

        Returns the subsatellite's rigid-equivalent states at the quadrature nodes, rows
        (theta, theta', Lambda, Lambda') (None unless ``record``), and the beads reeled.
        """
        p, v, reeled, rigid = kernels.integrate(
            self._p,
            self._v,
            self.masses,
            self.dim,
            tension,
            h,
            steps,
            self.integrator == "rk4",
            self.gravity == "hill",
            record,
            self._kernel_constants,
        )
        if reeled:
            for mass in self.masses[:reeled]:
                self.reeled_mass += float(mass)
            self._set_beads(self.masses[reeled:].copy())
        self._p, self._v = p, v
        return (rigid if record else None), reeled

    def _record_tip(self, tips, row: int, p: np.ndarray, v: np.ndarray) -> None:
        """Store the subsatellite's packed entries (xy, z; in-plane both are xy)."""
        tip = self._nodes - 1
        tips[row] = p[tip], p[-1], v[tip], v[-1]

    def _verlet(self, tension: float, h: float, steps: int, tips):
        half = 0.5 * h
        p, v = self._p, self._v
        if tips is not None:
            self._record_tip(tips, 0, p, v)
        a = self._accelerations(p, v, tension)
        reeled = 0
        for i in range(steps):
            kick = half * a
            v_half = v + kick
            p = p + h * v_half
            a = self._accelerations(p, v_half + kick, tension)  # at the predicted velocity
            v = v_half + half * a
            if tips is not None:
                self._record_tip(tips, i + 1, p, v)
            p, v, captured = self._capture(p, v)
            if captured:
                reeled += 1
                a = self._accelerations(p, v, tension)
        self._p, self._v = p, v
        weights = np.full(steps + 1, h)
        weights[[0, -1]] = half
        return weights, reeled

    def _rk4(self, tension: float, h: float, steps: int, tips):
        half, sixth = 0.5 * h, h / 6.0
        p, v = self._p, self._v
        reeled = 0
        for i in range(steps):
            a1 = self._accelerations(p, v, tension)
            p2, v2 = p + half * v, v + half * a1
            a2 = self._accelerations(p2, v2, tension)
            p3, v3 = p + half * v2, v + half * a2
            a3 = self._accelerations(p3, v3, tension)
            p4, v4 = p + h * v3, v + h * a3
            a4 = self._accelerations(p4, v4, tension)
            if tips is not None:
                for stage, (ps, vs) in enumerate(((p, v), (p2, v2), (p3, v3), (p4, v4))):
                    self._record_tip(tips, 4 * i + stage, ps, vs)
            p = p + sixth * (v + 2.0 * (v2 + v3) + v4)
            v = v + sixth * (a1 + 2.0 * (a2 + a3) + a4)
            p, v, captured = self._capture(p, v)
            reeled += captured
        self._p, self._v = p, v
        return np.tile(np.array([1.0, 2.0, 2.0, 1.0]) * sixth, steps), reeled

    def jacobi_integral(self, tension: float) -> float:
        """Jacobi integral (rotating-frame energy) including the reel tension as the potential
        ``tension * |r_1|``: conserved at constant tension without damping or capture."""
        nodes_p, nodes_v = self.positions, self.velocities
        p, v = nodes_p[1:], nodes_v[1:]
        kinetic = 0.5 * float(self.masses @ np.einsum("ij,ij->i", v, v))
        out_of_plane = p[:, 2] ** 2 if self.dim == 3 else 0.0
        if self.gravity == "hill":
            potential = -1.5 * p[:, 0] ** 2 + 0.5 * out_of_plane
        else:
            # -1/2 ((R + x)^2 + y^2) - R^3 / |R + r|, less the constant -3/2 R^2
            r2 = np.einsum("ij,ij->i", p, p)
            delta = (2.0 * self.radius * p[:, 0] + r2) / self.radius**2
            potential = -0.5 * (2.0 * self.radius * p[:, 0] + r2 - out_of_plane)
            potential -= self.radius**2 * np.expm1(-0.5 * np.log1p(delta))
        e = nodes_p[2:] - nodes_p[1:-1]
        stretch = np.maximum(np.sqrt(np.einsum("ij,ij->i", e, e)) - self.rest_length, 0.0)
        elastic = 0.5 * self.stiffness / self.rest_length * float(stretch @ stretch)
        reel = tension * math.sqrt(p[0] @ p[0])
        return kinetic + float(self.masses @ potential) + elastic + reel
