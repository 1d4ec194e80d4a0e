"""F-15-like fighter: 6-DOF rigid body with JSBSim's public aerodynamics, engines and actuators.

Flat Earth; ISA atmosphere; constant gravity by default, or JSBSim's gravity and Earth
rotation (``F15Params(gravity_model="jsbsim")``, :mod:`tether_env.physics.earth`); two engines
with a first-order spool lag; four actuators (left stabilator, right stabilator, aileron,
rudder) with first-order lag, position and rate limits. Everything is vectorised over a
leading batch axis and accepts complex input (complex-step Jacobians), so one call propagates a
whole set of sigma points or a batch of environments. US customary units (ft, slug, lbf, s),
angles in radians.

State ``x`` (:data:`STATE_NAMES`, 19 components)::

    0-2   north, east (ft), altitude (ft, up)
    3-5   body velocity u, v, w (ft/s)
    6-9   unit quaternion q0..q3 (scalar first), body to north-east-down
    10-12 body rates p, q, r (rad/s)
    13-14 engine power level of the left and right engine, 0 (idle) .. 1 (military)
    15-18 effective deflections: left stabilator, right stabilator, aileron, rudder (rad)

Control ``u`` (:data:`CONTROL_NAMES`, 5 components): the four surface commands (rad) and the
throttle (0..1, both engines).

Fault parameters ``p`` (:data:`PARAMETER_NAMES`, 10 components): the command entering actuator
``i`` is ``k_i * u_i + b_i`` (i = left stabilator, right stabilator, aileron, rudder; so the
actuator state is the effective deflection), then the fraction of lift lost to wing damage and
its rolling-moment coefficient. Nominal: k = 1, b = 0, no damage (:data:`NOMINAL_PARAMETERS`).
A locked surface is k = 0, b = lock position; a hard-over is k = 0, b = the offset.

Modelling choices beyond the JSBSim file (see :class:`F15Params`):

* JSBSim has one symmetric stabilator. Each half carries half of CLδe, Cmδe and CDδe (the
  model's ``fcs/elevator-pos-rad`` is the mean of the two halves, so a symmetric deflection
  reproduces JSBSim exactly), and the lift of each half acts at ``stabilator_arm_ft`` from the
  plane of symmetry, adding a rolling moment ``qbar S (CLδe / 2)(δ_left - δ_right) y_s``.
* CLq: see :func:`tether_env.physics.f15_data.load_f15_data` (default: sign corrected).
* :meth:`F15Params.jsbsim_faithful` replicates JSBSim's own f15 where we deliberately differ:
  its file's sign of CLq and its gravity and rotating Earth.
* The angle-of-attack-rate terms (CLα̇, Cmα̇) are solved exactly: lift is linear in α̇ and α̇ is
  linear in the body accelerations, so α̇ follows from one scalar equation, where JSBSim uses
  the previous time step's α̇.
* Thrust follows JSBSim's FGTurbine without afterburner: ``T = T_mil (idle + (1 - idle) mil
  n²)`` with the engine power level n lagging the throttle (``engine_time_constant``).
* Fuel is not burnt, the landing gear is up and ground effect uses the altitude above sea level.

Real float64 input runs compiled kernels (:mod:`tether_env.physics.f15_kernels`, numba); complex
input, and every input of a plant built with ``use_kernels=False``, runs the numpy reference
(:meth:`F15Plant._evaluate`), which the kernels reproduce to a few units in the last place.
"""

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import scipy.optimize

from tether_env.physics import earth
from tether_env.physics.atmosphere import calibrated_to_true_airspeed, isa
from tether_env.physics.f15_data import AERO_AXES, F15Data, load_f15_data
from tether_env.physics.f15_kernels import (
    N_AUXILIARY,
    advance_rows,
    evaluate_rows,
    flatten_model,
    pack_model,
)

__all__ = [
    "CONTROL_NAMES",
    "MEASUREMENT_NAMES",
    "NOMINAL_PARAMETERS",
    "PARAMETER_NAMES",
    "STATE_NAMES",
    "F15Params",
    "F15Plant",
    "FlightModes",
    "TrimResult",
    "euler_from_quaternion",
    "euler_from_quaternion_analytic",
    "flight_modes",
    "quaternion_from_euler",
]

STATE_NAMES = (
    "north_ft", "east_ft", "altitude_ft",
    "u_fps", "v_fps", "w_fps",
    "q0", "q1", "q2", "q3",
    "p_rad_s", "q_rad_s", "r_rad_s",
    "power_left", "power_right",
    "stabilator_left_rad", "stabilator_right_rad", "aileron_rad", "rudder_rad",
)  # fmt: skip
CONTROL_NAMES = (
    "stabilator_left_cmd_rad", "stabilator_right_cmd_rad", "aileron_cmd_rad", "rudder_cmd_rad",
    "throttle",
)  # fmt: skip
SURFACE_NAMES = ("stabilator_left", "stabilator_right", "aileron", "rudder")
PARAMETER_NAMES = (
    *(f"k_{s}" for s in SURFACE_NAMES),
    *(f"b_{s}" for s in SURFACE_NAMES),
    "wing_lift_loss",
    "wing_roll_coefficient",
)
NOMINAL_PARAMETERS = np.array([1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
MEASUREMENT_NAMES = (
    "airspeed_fps", "alpha_rad", "beta_rad", "p_rad_s", "q_rad_s", "r_rad_s",
    "roll_rad", "pitch_rad", "yaw_rad", "altitude_ft",
    "specific_force_x_fps2", "specific_force_y_fps2", "specific_force_z_fps2",
)  # fmt: skip
N_STATE, N_CONTROL, N_PARAMETER = len(STATE_NAMES), len(CONTROL_NAMES), len(PARAMETER_NAMES)
_QUAT = slice(6, 10)
_DRAG, _SIDE, _LIFT, _ROLL, _PITCH, _YAW = range(6)


@dataclass(frozen=True)
class F15Params:
    """Physical parameters beyond the JSBSim file, and the knobs of model mismatch.

    The truth plant of the environment uses the defaults; a prior model for a filter or
    controller is an :class:`F15Plant` built with other values.

    Parameters
    ----------
    clq_sign : {"physical", "jsbsim"}
        Sign of CLq (see :func:`~tether_env.physics.f15_data.load_f15_data`).
    mass_scale, inertia_scale, thrust_scale : float
        Multipliers of the loaded mass, the inertia tensor and the engine thrust.
    coefficient_scale : dict
        Multiplier per JSBSim coefficient name, e.g. ``{"aero/coefficient/Cmalpha": 0.9}``.
    actuator_time_constant : tuple of 4 float
        First-order lag of each actuator (s). 0.05 s (20 rad/s bandwidth) is a typical
        hydraulic servo; JSBSim's model has none (pure rate limit).
    engine_time_constant : float
        First-order spool lag of the engine power level (s).
    stabilator_arm_ft : float
        Lateral distance of each stabilator half's centre of lift from the plane of symmetry:
        8.6 ft = 0.2 b, the centroid (about 42 % of the exposed semi-span) of a panel between the
        tail booms (about 4.7 ft) and the 14.1 ft semi-span of the F-15's 28.25 ft stabilator.
    gravity_model : {"constant", "jsbsim"}
        "constant": ``gravity_fps2`` along the local vertical, no Earth rotation (a flat,
        non-rotating Earth). "jsbsim": the gravity JSBSim flies its f15 in, at the height of the
        state and the latitude ``latitude_rad`` of the origin (:mod:`tether_env.physics.earth`):
        WGS84 gravitation with the J2 term plus the centripetal acceleration of the Earth's
        rotation, and the Coriolis acceleration -2 Ω × v in the velocity equation. The
        velocities stay relative to the Earth, as JSBSim's are.
    gravity_fps2 : float
        Gravitational acceleration of the "constant" model.
    latitude_rad : float
        Geodetic latitude of the flat Earth's origin for the "jsbsim" model; 0, the equator, is
        where :class:`~tether_env.envs.f15_jsbsim.JSBSimF15` starts JSBSim.
    """

    clq_sign: Literal["physical", "jsbsim"] = "physical"
    mass_scale: float = 1.0
    inertia_scale: float = 1.0
    thrust_scale: float = 1.0
    coefficient_scale: dict = field(default_factory=dict)
    actuator_time_constant: tuple = (0.05, 0.05, 0.05, 0.05)
    engine_time_constant: float = 1.0
    stabilator_arm_ft: float = 8.6
    gravity_model: Literal["constant", "jsbsim"] = "constant"
    gravity_fps2: float = 32.174049
    latitude_rad: float = 0.0

    def __post_init__(self):
        if self.gravity_model not in ("constant", "jsbsim"):
            raise ValueError(
                f"gravity_model must be 'constant' or 'jsbsim', got {self.gravity_model!r}"
            )

    @classmethod
    def jsbsim_faithful(cls, **overrides) -> "F15Params":
        """The parameters that replicate JSBSim's own f15 where our defaults differ on purpose:
        the file's sign of CLq (``clq_sign="jsbsim"``) and JSBSim's gravity and rotating Earth
        (``gravity_model="jsbsim"``); ``overrides`` sets any other field.

        The other differences of :mod:`tether_env.envs.f15_jsbsim` remain (fuel burn, spool
        dynamics, the FCS's yaw damper, and, the largest in a pitch doublet, our actuators'
        0.05 s lag, kept because RK4 is stable only for steps below 2.8 time constants and the
        filters take 0.02 s steps)."""
        return cls(**{"clq_sign": "jsbsim", "gravity_model": "jsbsim", **overrides})


@dataclass(frozen=True)
class TrimResult:
    """Steady wings-level flight found by :meth:`F15Plant.trim` (scipy-style result)."""

    x: np.ndarray
    u: np.ndarray
    alpha: float
    stabilator: float
    throttle: float
    residual: np.ndarray
    success: bool
    status: int
    message: str


@dataclass(frozen=True)
class FlightModes:
    """Natural frequency (rad/s) and damping ratio of the classical modes of a linearisation."""

    short_period: tuple
    phugoid: tuple
    dutch_roll: tuple
    eigenvalues: np.ndarray


_FLOAT64 = np.dtype(np.float64)


def _float_rows(a):
    """a as a C-contiguous float64 array of rows (a view where it is one already), or None
    for complex, object or more than 2-D input."""
    if type(a) is not np.ndarray:
        a = np.asarray(a)
    if a.dtype is not _FLOAT64:
        if a.dtype.kind not in "fiub":
            return None
        a = a.astype(np.float64)
    if a.ndim == 1:
        a = a[None]
    elif a.ndim != 2:
        return None
    if not a.flags.c_contiguous:
        a = np.ascontiguousarray(a)
    return a


def _clip(x, low, high):
    """Clip that keeps the imaginary part (complex step) where x is inside the limits.

    numpy orders complex numbers by their real part first, so minimum/maximum clip on it.
    """
    return np.minimum(np.maximum(x, low), high)


def _abs(x):
    """|x| whose complex-step derivative at a real 0 is 0, the mean of both sides (as central
    differences give), so that |beta| leaves a symmetric trim longitudinal."""
    return np.where(np.real(x) < 0, -x, np.where(np.real(x) > 0, x, np.real(x)))


def _lookup(grid, x):
    """Cell index and clamped weight of x in a sorted grid (linear interpolation)."""
    i = np.minimum(
        np.maximum(np.searchsorted(grid, np.real(x), side="right") - 1, 0), len(grid) - 2
    )
    weight = (x - grid[i]) / (grid[i + 1] - grid[i])
    return i, _clip(weight, 0.0, 1.0)


def _bilinear(table, rows, columns, x, y):
    """Clamped bilinear interpolation of table[rows, columns, ...] at (x, y): shape (..., K)."""
    i, wx = _lookup(rows, x)
    j, wy = _lookup(columns, y)
    low = table[i, j].T + wx * (table[i + 1, j].T - table[i, j].T)
    high = table[i, j + 1].T + wx * (table[i + 1, j + 1].T - table[i, j + 1].T)
    return low + wy * (high - low)


def euler_from_quaternion(quat):
    """Roll, pitch, yaw (rad) of body-to-NED quaternions, each of shape (K,)."""
    q0, q1, q2, q3 = np.real(np.atleast_2d(quat)).T
    roll = np.arctan2(2 * (q0 * q1 + q2 * q3), 1 - 2 * (q1**2 + q2**2))
    pitch = np.arcsin(np.clip(2 * (q0 * q2 - q3 * q1), -1.0, 1.0))
    yaw = np.arctan2(2 * (q0 * q3 + q1 * q2), 1 - 2 * (q2**2 + q3**2))
    return roll, pitch, yaw


def _half_angle_atan2(y, x):
    """atan2(y, x) as 2 atan(y / (r + x)): analytic (complex step) away from x <= 0, y = 0."""
    return 2.0 * np.arctan(y / (np.sqrt(x * x + y * y) + x))


def euler_from_quaternion_analytic(quat):
    """Roll, pitch, yaw of quaternions (..., 4) as :func:`euler_from_quaternion`, in forms that
    are analytic inside the flight envelope (|roll| < 180°, |pitch| < 90°, |yaw| < 180°), so that
    a complex step through them keeps its derivative (the filters' Jacobians); the quaternion is
    normalised with a complex-analytic norm. :func:`euler_from_quaternion` is the real-valued
    form (any attitude, pitch clipped to its range) used for reporting and the environment."""
    quat = quat / np.sqrt(np.sum(quat * quat, axis=-1, keepdims=True))
    q0, q1, q2, q3 = np.moveaxis(quat, -1, 0)
    roll = _half_angle_atan2(2 * (q0 * q1 + q2 * q3), 1 - 2 * (q1 * q1 + q2 * q2))
    pitch = np.arcsin(2 * (q0 * q2 - q3 * q1))
    yaw = _half_angle_atan2(2 * (q0 * q3 + q1 * q2), 1 - 2 * (q2 * q2 + q3 * q3))
    return roll, pitch, yaw


def quaternion_from_euler(roll, pitch, yaw):
    """Body-to-NED quaternion(s) of 3-2-1 Euler angles, shape (..., 4)."""
    cr, sr = np.cos(np.asarray(roll) / 2), np.sin(np.asarray(roll) / 2)
    cp, sp = np.cos(np.asarray(pitch) / 2), np.sin(np.asarray(pitch) / 2)
    cy, sy = np.cos(np.asarray(yaw) / 2), np.sin(np.asarray(yaw) / 2)
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


class F15Plant:
    """The F-15-like plant: dynamics ``f(x, u, p)``, measurements ``h(x, u, p)``, RK4, trim.

    Parameters
    ----------
    params : F15Params, optional
        Physical parameters and mismatch knobs.
    data : F15Data, optional
        Parsed JSBSim model; loaded from the installed package when omitted.
    use_kernels : bool
        Evaluate real input with the compiled kernels (default); False runs the numpy
        reference for every input.

    Examples
    --------
    >>> plant = F15Plant()
    >>> trim = plant.trim(altitude_ft=20_000.0, airspeed_fps=780.0)
    >>> x1 = plant.step(trim.x, trim.u, dt=0.01)           # one RK4 step, shape (19,)
    >>> xdot = plant.f(np.tile(trim.x, (64, 1)), np.tile(trim.u, (64, 1)))  # batch of 64
    """

    def __init__(
        self,
        params: F15Params | None = None,
        data: F15Data | None = None,
        use_kernels: bool = True,
    ):
        self.params = params if params is not None else F15Params()
        self.data = data if data is not None else load_f15_data(clq_sign=self.params.clq_sign)
        d, prm = self.data, self.params
        aero = d.aero
        unknown = set(prm.coefficient_scale) - set(aero.names)
        if unknown:
            raise ValueError(f"unknown coefficients in coefficient_scale: {sorted(unknown)}")
        scale = np.array([prm.coefficient_scale.get(n, 1.0) for n in aero.names])
        # Constant factors (value, area, reference length) folded into one vector per coefficient.
        factor = aero.value * scale * aero.reference_length * d.wing_area
        # Coefficients sorted by (alpha-rate term, axis) so that one add.reduceat sums each
        # axis in a fixed order (a BLAS product would make batches differ in the last bit).
        group = aero.axis + len(AERO_AXES) * aero.alphadot
        order = np.argsort(group, kind="stable")
        self._coefficient_order = order
        self._coefficient_factor = factor[order][:, None]
        self._table = np.moveaxis(aero.table[order], 0, -1)  # (n_alpha, n_mach, n_coefficients)
        self._variables = aero.variables[order].T  # (n_factors, n_coefficients)
        self._groups, self._group_starts = np.unique(group[order], return_index=True)
        functions = aero.functions
        self._function_grid = np.unique(np.concatenate([f[2] for f in functions] or [[0.0, 1.0]]))
        self._function_table = np.array(
            [np.interp(self._function_grid, f[2], f[3]) for f in functions]
        ).reshape(len(functions), -1)
        self._engine_table = np.stack([d.engine.idle, d.engine.mil], axis=-1)
        self._mass = d.mass.mass * prm.mass_scale
        self._inertia = d.mass.inertia * prm.inertia_scale
        self._inertia_inv = np.linalg.inv(self._inertia)
        cg = d.mass.cg_structural_ft
        to_body = np.array([-1.0, 1.0, -1.0])
        self._aero_arm = (d.aero_reference_structural_ft - cg) * to_body
        self._engine_arms = (d.engine.locations_structural_ft - cg) * to_body
        self._clde = (
            aero.value[aero.index("aero/coefficient/CLDe")]
            * scale[aero.index("aero/coefficient/CLDe")]
        )
        limits = (d.stabilator, d.stabilator, d.aileron, d.rudder)
        self.surface_min = np.array([s.minimum for s in limits])
        self.surface_max = np.array([s.maximum for s in limits])
        self.surface_rate = np.array([s.rate for s in limits])
        self._tau_col = np.asarray(prm.actuator_time_constant, dtype=float)[:, None]
        self._surface_min_col = self.surface_min[:, None]
        self._surface_max_col = self.surface_max[:, None]
        self._surface_rate_col = self.surface_rate[:, None]
        self.nominal_parameters = NOMINAL_PARAMETERS.copy()
        self._earth_origin = earth.origin(prm.latitude_rad)
        self._earth_rate = earth.earth_rate(prm.latitude_rad)
        self._earth_radii = earth.radii(prm.latitude_rad)
        self.use_kernels = bool(use_kernels)
        self._kernel_model = pack_model(self)
        self._kernel_arrays = flatten_model(self._kernel_model)
        self._nominal_row = NOMINAL_PARAMETERS[None].copy()

    # ------------------------------------------------------------------ dynamics
    def _rows(self, x, u, p):
        x = np.asarray(x)
        single = x.ndim == 1
        x = np.atleast_2d(x)
        u = np.broadcast_to(np.atleast_2d(np.asarray(u)), (x.shape[0], N_CONTROL))
        if p is None:
            p = self.nominal_parameters
        p = np.broadcast_to(np.atleast_2d(np.asarray(p)), (x.shape[0], N_PARAMETER))
        if x.shape[1] != N_STATE:
            raise ValueError(f"x must have {N_STATE} columns, got shape {x.shape}")
        return x, u, p, single

    def _kernel_rows(self, x, u, p):
        """(x, u, p, single) as C-contiguous float64 rows for the kernels, u and p with one row
        or as many as x; None where the numpy reference runs instead (kernels off, complex or
        object input, or shapes that only broadcasting resolves)."""
        if not self.use_kernels:
            return None
        single = np.ndim(x) == 1
        x = _float_rows(x)
        u = _float_rows(u)
        p = self._nominal_row if p is None else _float_rows(p)
        if x is None or u is None or p is None:
            return None
        rows = x.shape[0]
        if (
            x.shape[1] != N_STATE
            or u.shape[1] != N_CONTROL
            or p.shape[1] != N_PARAMETER
            or (u.shape[0] != rows and u.shape[0] != 1)
            or (p.shape[0] != rows and p.shape[0] != 1)
        ):
            return None
        return x, u, p, single

    def _kernel_evaluate(self, x, u, p):
        """Kernel derivative (K, 19) and auxiliary variables (K, 14) of rows from _kernel_rows."""
        xdot = np.empty((x.shape[0], N_STATE))
        aux = np.empty((x.shape[0], N_AUXILIARY))
        evaluate_rows(x, u, p, xdot, aux, *self._kernel_arrays)
        return xdot, aux

    def _kernel_advance(self, x, u, p, dt, steps, measure):
        """Kernel state after ``steps`` RK4 steps and (if ``measure``) its measurements."""
        x_next = np.empty((x.shape[0], N_STATE))
        y = np.empty((x.shape[0], len(MEASUREMENT_NAMES) if measure else 0))
        advance_rows(x, u, p, float(dt), steps, x_next, y, *self._kernel_arrays)
        return x_next, y

    def _evaluate(self, x, u, p):
        """State derivative (K, 19) and auxiliary flight variables, all rows at once.

        Works on component-major views (one row per state component) so that each operation
        acts on a whole batch; the cost is dominated by the number of numpy calls.
        """
        d, prm = self.data, self.params
        xt, ut, pt = x.T, u.T, p.T
        uu, vv, ww = xt[3], xt[4], xt[5]
        q0, q1, q2, q3 = xt[6], xt[7], xt[8], xt[9]
        pp, qq, rr = xt[10], xt[11], xt[12]
        power, surfaces = xt[13:15], xt[15:19]
        altitude = xt[2]

        target = _clip(pt[0:4] * ut[0:4] + pt[4:8], self._surface_min_col, self._surface_max_col)
        rate = _clip(
            (target - surfaces) / self._tau_col, -self._surface_rate_col, self._surface_rate_col
        )
        power_rate = (_clip(ut[4], 0.0, 1.0) - power) / prm.engine_time_constant

        _, _, density, sound_speed = isa(altitude)
        uw2 = uu * uu + ww * ww
        speed = np.sqrt(uw2 + vv * vv)
        # atan2(w, u) in a form that is analytic (complex step) away from u <= 0, w = 0.
        alpha = 2.0 * np.arctan(ww / (np.sqrt(uw2) + uu))
        beta = np.arcsin(vv / speed)
        mach = speed / sound_speed
        qbar = 0.5 * density * speed * speed
        left, right = surfaces[0], surfaces[1]
        half_span_rate = d.span / (2.0 * speed)
        variables = [
            np.ones_like(alpha),
            alpha,
            beta,
            _abs(beta),
            mach,
            0.5 * (left + right),
            0.5 * (_abs(left) + _abs(right)),
            surfaces[2],
            surfaces[3],
            d.chord / (2.0 * speed),
            half_span_rate,
            pp,
            qq,
            rr,
        ]  # in the order of AERO_VARIABLES
        if len(self._function_table):
            i, weight = _lookup(self._function_grid, altitude / d.span)
            table = self._function_table
            variables.extend(table[:, i] + weight * (table[:, i + 1] - table[:, i]))
        variables = np.array(variables)

        coefficients = _bilinear(self._table, d.aero.alpha_grid, d.aero.mach_grid, alpha, mach)
        coefficients = coefficients * self._coefficient_factor * qbar
        coefficients = coefficients * np.prod(variables[self._variables], axis=0)
        groups = np.zeros((2 * len(AERO_AXES),) + alpha.shape, dtype=coefficients.dtype)
        groups[self._groups] = np.add.reduceat(coefficients, self._group_starts, axis=0)
        lift_kept = 1.0 - pt[8]
        groups[_LIFT] *= lift_kept
        groups[_LIFT + 6] *= lift_kept
        groups[_ROLL] += (
            qbar
            * d.wing_area
            * (d.span * pt[9] + 0.5 * self._clde * (left - right) * prm.stabilator_arm_ft)
        )

        # Wind to body axes for the static terms and the per-unit-alpha-rate terms together.
        ca, sa, cb, sb = np.cos(alpha), np.sin(alpha), np.cos(beta), np.sin(beta)
        wind = groups.reshape(2, 6, -1)
        drag, side, lift = wind[:, _DRAG], wind[:, _SIDE], wind[:, _LIFT]
        fx = -drag * (ca * cb) - side * (ca * sb) + lift * sa
        fy = -drag * sb + side * cb
        fz = -drag * (sa * cb) - side * (sa * sb) - lift * ca
        ax, ay, az = self._aero_arm
        mx = wind[:, _ROLL] + ay * fz - az * fy
        my = wind[:, _PITCH] + az * fx - ax * fz
        mz = wind[:, _YAW] + ax * fy - ay * fx

        engine = _bilinear(self._engine_table, d.engine.mach, d.engine.altitude_ft, mach, altitude)
        idle, mil = engine[0], engine[1]
        thrust = (d.engine.mil_thrust_lbf * prm.thrust_scale) * (
            idle + (1.0 - idle) * mil * power**2
        )
        arms = self._engine_arms
        total_thrust = thrust[0] + thrust[1]

        # Body components of the local north and down (rows of the body-to-NED matrix).
        north_x = q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3
        north_y = 2 * (q1 * q2 - q0 * q3)
        north_z = 2 * (q1 * q3 + q0 * q2)
        down_x = 2 * (q1 * q3 - q0 * q2)
        down_y = 2 * (q2 * q3 + q0 * q1)
        down_z = q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3
        if prm.gravity_model == "constant":
            g = prm.gravity_fps2
            gx, gy, gz = g * down_x, g * down_y, g * down_z
            cor_x = qq * ww - rr * vv
            cor_y = rr * uu - pp * ww
            cor_z = pp * vv - qq * uu
        else:
            g_north, g_down = earth.apparent_gravity(altitude, *self._earth_origin)
            gx = g_north * north_x + g_down * down_x
            gy = g_north * north_y + g_down * down_y
            gz = g_north * north_z + g_down * down_z
            # Velocity relative to the rotating Earth: (ω + 2 Ω) × v, as JSBSim's FGAccelerations.
            earth_north, earth_down = self._earth_rate
            wx = pp + 2 * (earth_north * north_x + earth_down * down_x)
            wy = qq + 2 * (earth_north * north_y + earth_down * down_y)
            wz = rr + 2 * (earth_north * north_z + earth_down * down_z)
            cor_x = wy * ww - wz * vv
            cor_y = wz * uu - wx * ww
            cor_z = wx * vv - wy * uu
        m = self._mass
        ax_static = (fx[0] + total_thrust) / m + gx - cor_x
        az_static = fz[0] / m + gz - cor_z
        alpha_dot = (uu * az_static - ww * ax_static) / (uw2 - (uu * fz[1] - ww * fx[1]) / m)
        force_x = fx[0] + total_thrust + alpha_dot * fx[1]
        force_y = fy[0] + alpha_dot * fy[1]
        force_z = fz[0] + alpha_dot * fz[1]
        moment = np.array(
            [
                mx[0] + alpha_dot * mx[1],
                my[0] + alpha_dot * my[1] + arms[0, 2] * thrust[0] + arms[1, 2] * thrust[1],
                mz[0] + alpha_dot * mz[1] - arms[0, 1] * thrust[0] - arms[1, 1] * thrust[1],
            ]
        )
        omega = xt[10:13]
        inertia, inertia_inv = self._inertia[:, :, None], self._inertia_inv[:, :, None]
        h = (inertia * omega).sum(axis=1)
        gyro = np.array([qq * h[2] - rr * h[1], rr * h[0] - pp * h[2], pp * h[1] - qq * h[0]])
        omega_dot = (inertia_inv * (moment - gyro)).sum(axis=1)

        # v_ned = v + 2 q0 (e x v) + 2 e x (e x v), e = (q1, q2, q3).
        c1 = q2 * ww - q3 * vv
        c2 = q3 * uu - q1 * ww
        c3 = q1 * vv - q2 * uu
        north = uu + 2 * (q0 * c1 + q2 * c3 - q3 * c2)
        east = vv + 2 * (q0 * c2 + q3 * c1 - q1 * c3)
        down = ww + 2 * (q0 * c3 + q1 * c2 - q2 * c1)
        # The quaternion is the attitude against the local level, p, q, r the rates against the
        # Earth: on the curved Earth the level turns under the aircraft (the transport rate).
        level_p, level_q, level_r = pp, qq, rr
        if prm.gravity_model == "jsbsim":
            rho_n, rho_e, rho_d = earth.transport_rate(north, east, altitude, *self._earth_radii)
            east_x = 2 * (q1 * q2 + q0 * q3)
            east_y = q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3
            east_z = 2 * (q2 * q3 - q0 * q1)
            level_p = pp - (rho_n * north_x + rho_e * east_x + rho_d * down_x)
            level_q = qq - (rho_n * north_y + rho_e * east_y + rho_d * down_y)
            level_r = rr - (rho_n * north_z + rho_e * east_z + rho_d * down_z)
        xdot = np.array(
            [
                north, east, -down,
                force_x / m + gx - cor_x, force_y / m + gy - cor_y, force_z / m + gz - cor_z,
                -0.5 * (level_p * q1 + level_q * q2 + level_r * q3),
                0.5 * (level_p * q0 + level_r * q2 - level_q * q3),
                0.5 * (level_q * q0 - level_r * q1 + level_p * q3),
                0.5 * (level_r * q0 + level_q * q1 - level_p * q2),
                omega_dot[0], omega_dot[1], omega_dot[2],
                power_rate[0], power_rate[1],
                rate[0], rate[1], rate[2], rate[3],
            ]
        ).T  # fmt: skip
        auxiliary = {
            "airspeed": speed,
            "alpha": alpha,
            "beta": beta,
            "mach": mach,
            "qbar": qbar,
            "alpha_dot": alpha_dot,
            "specific_force": np.array([force_x, force_y, force_z]).T / m,
            "thrust": thrust.T,
        }
        return xdot, auxiliary

    def f(self, x, u, p=None):
        """State derivative ``dx/dt = f(x, u, p)``.

        Parameters
        ----------
        x : array_like, shape (K, 19) or (19,)
        u : array_like, shape (K, 5) or (5,)
        p : array_like, shape (K, 10) or (10,), optional
            Fault parameters; nominal when omitted.

        Returns
        -------
        ndarray of the shape of ``x``
        """
        rows = self._kernel_rows(x, u, p)
        if rows is not None:
            x, u, p, single = rows
            xdot, _ = self._kernel_evaluate(x, u, p)
            return xdot[0] if single else xdot
        x, u, p, single = self._rows(x, u, p)
        xdot, _ = self._evaluate(x, u, p)
        return xdot[0] if single else xdot

    def outputs(self, x, u, p=None) -> dict:
        """Flight variables: airspeed, alpha, beta, mach, qbar, alpha_dot, specific force,
        thrust per engine, and roll/pitch/yaw (each an array over the rows)."""
        rows = self._kernel_rows(x, u, p)
        if rows is not None:
            _, aux = self._kernel_evaluate(*rows[:3])
            out = {name: aux[:, i] for i, name in enumerate(("airspeed", "alpha", "beta"))}
            out["mach"], out["qbar"], out["alpha_dot"] = aux[:, 3], aux[:, 4], aux[:, 5]
            out["specific_force"], out["thrust"] = aux[:, 6:9], aux[:, 9:11]
            out["roll"], out["pitch"], out["yaw"] = aux[:, 11], aux[:, 12], aux[:, 13]
            return out
        x, u, p, _ = self._rows(x, u, p)
        _, auxiliary = self._evaluate(x, u, p)
        auxiliary["roll"], auxiliary["pitch"], auxiliary["yaw"] = euler_from_quaternion(x[:, _QUAT])
        return auxiliary

    def h(self, x, u, p=None):
        """Measurement function: the true values of :data:`MEASUREMENT_NAMES`, shape (K, 13)."""
        rows = self._kernel_rows(x, u, p)
        if rows is not None:
            x, u, p, single = rows
            _, y = self._kernel_advance(x, u, p, 0.0, 0, True)
            return y[0] if single else y
        x, u, p, single = self._rows(x, u, p)
        out = self.outputs(x, u, p)
        y = np.column_stack(
            [
                out["airspeed"], out["alpha"], out["beta"], x[:, 10], x[:, 11], x[:, 12],
                out["roll"], out["pitch"], out["yaw"], x[:, 2], out["specific_force"],
            ]
        )  # fmt: skip
        return y[0] if single else y

    def step(self, x, u, p=None, dt: float = 0.01):
        """One classical RK4 step with u and p held; the quaternion is renormalised after it."""
        rows = self._kernel_rows(x, u, p)
        if rows is not None:
            x, u, p, single = rows
            x_next, _ = self._kernel_advance(x, u, p, dt, 1, False)
            return x_next[0] if single else x_next
        x, u, p, single = self._rows(x, u, p)
        k1, _ = self._evaluate(x, u, p)
        k2, _ = self._evaluate(x + 0.5 * dt * k1, u, p)
        k3, _ = self._evaluate(x + 0.5 * dt * k2, u, p)
        k4, _ = self._evaluate(x + dt * k3, u, p)
        x_next = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        x_next[:, _QUAT] /= np.linalg.norm(x_next[:, _QUAT], axis=1, keepdims=True)
        return x_next[0] if single else x_next

    def advance(self, x, u, p=None, dt: float = 0.01, steps: int = 1):
        """``steps`` calls of :meth:`step` followed by :meth:`h` at the end state, in one call.

        Parameters
        ----------
        x, u, p : array_like
            As for :meth:`f`; u and p are held over all steps.
        dt : float
            Step of each RK4 step.
        steps : int
            Number of RK4 steps (0 measures x itself).

        Returns
        -------
        x_next : ndarray of the shape of ``x``
        y : ndarray, shape (K, 13) or (13,)
            :meth:`h` at ``x_next``.
        """
        steps = int(steps)
        if steps < 0:
            raise ValueError(f"steps must be >= 0, got {steps}")
        rows = self._kernel_rows(x, u, p)
        if rows is not None:
            x, u, p, single = rows
            x_next, y = self._kernel_advance(x, u, p, dt, steps, True)
            return (x_next[0], y[0]) if single else (x_next, y)
        x_next = np.asarray(x)
        for _ in range(steps):
            x_next = self.step(x_next, u, p, dt)
        return x_next, self.h(x_next, u, p)

    # ------------------------------------------------------------------ trim, linearisation
    def level_state(self, altitude_ft, airspeed_fps, alpha, stabilator, throttle, heading=0.0):
        """State and control of wings-level flight at zero flight-path angle."""
        x = np.zeros(N_STATE)
        x[2] = altitude_ft
        x[3], x[5] = airspeed_fps * np.cos(alpha), airspeed_fps * np.sin(alpha)
        x[_QUAT] = quaternion_from_euler(0.0, alpha, heading)
        x[13:15] = throttle
        x[15:17] = stabilator
        u = np.array([stabilator, stabilator, 0.0, 0.0, throttle])
        return x, u

    def trim(
        self,
        altitude_ft: float = 20_000.0,
        airspeed_fps: float | None = 780.0,
        calibrated_airspeed_kt: float | None = None,
        p=None,
    ) -> TrimResult:
        """Steady, straight, wings-level flight: solve u' = w' = q' = 0 for alpha, stabilator and
        throttle (both stabilator halves equal).

        Give either the true airspeed (ft/s) or the calibrated airspeed (kt).
        """
        if calibrated_airspeed_kt is not None:
            airspeed_fps = float(
                calibrated_to_true_airspeed(calibrated_airspeed_kt * 1.6878098571, altitude_ft)
            )

        def residual(z):
            x, u = self.level_state(altitude_ft, airspeed_fps, *z)
            return self.f(x, u, p)[[3, 5, 11]] / np.array([1.0, 1.0, 0.1])

        solution = scipy.optimize.root(residual, np.array([0.05, -0.03, 0.7]), method="hybr")
        x, u = self.level_state(altitude_ft, airspeed_fps, *solution.x)
        res = self.f(x, u, p)
        alpha, stabilator, throttle = solution.x
        inside = 0.0 <= throttle <= 1.0 and self.surface_min[0] <= stabilator <= self.surface_max[0]
        # Steady: constant velocity and rates. The attitude is constant too on a flat Earth; on
        # JSBSim's curved one it turns with the local level (the transport rate), as in JSBSim.
        largest = np.max(np.abs(res[[3, 4, 5, 10, 11, 12]]))
        success = bool(solution.success and inside and largest < 1e-8)
        if not inside:
            message = "trim needs a control beyond its limits"
        elif solution.success and not success:
            # Off the equator the Coriolis acceleration pushes a wings-level aircraft sideways.
            message = f"wings-level flight is not steady here: residual {largest:.3g} in x'"
        else:
            message = solution.message
        return TrimResult(x, u, alpha, stabilator, throttle, res, success, solution.status, message)


def flight_modes(a, airspeed_fps: float) -> FlightModes:
    """Short-period, phugoid and Dutch-roll frequency and damping of a linearisation.

    Each complex eigenvector is split into its longitudinal (u, w, q, pitch) and lateral
    (v, p, r, roll, yaw) motion, velocities scaled by the airspeed; the longitudinal pairs of
    highest and lowest frequency are the short period and the phugoid, the lateral pair is the
    Dutch roll. The attitude enters through the quaternion's vector part (twice the angle).
    """
    values, vectors = np.linalg.eig(a)
    scale = np.ones(N_STATE)
    scale[3:6] = 1.0 / airspeed_fps
    scale[7:10] = 2.0
    longitudinal = [3, 5, 8, 11]
    lateral = [4, 7, 9, 10, 12]
    modes = {"longitudinal": [], "lateral": []}
    for value, vector in zip(values, vectors.T, strict=True):
        if value.imag <= 1e-9:
            continue
        weighted = np.abs(vector * scale) ** 2
        kind = (
            "longitudinal" if weighted[longitudinal].sum() > weighted[lateral].sum() else "lateral"
        )
        modes[kind].append(value)

    def frequency_damping(value):
        omega = abs(value)
        return omega, -value.real / omega

    long_modes = sorted(modes["longitudinal"], key=abs)
    lat_modes = sorted(modes["lateral"], key=abs)
    if len(long_modes) < 2 or not lat_modes:
        raise ValueError(f"could not identify the modes from eigenvalues {values}")
    return FlightModes(
        short_period=frequency_damping(long_modes[-1]),
        phugoid=frequency_damping(long_modes[0]),
        dutch_roll=frequency_damping(lat_modes[-1]),
        eigenvalues=values,
    )
