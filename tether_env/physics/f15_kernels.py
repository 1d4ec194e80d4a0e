"""Compiled (numba) kernels of the F-15-like plant for real float64 input.

The same model as :meth:`tether_env.physics.f15.F15Plant._evaluate` (the numpy reference, which
also serves complex input for complex-step Jacobians), written row by row as scalar loops: the
numpy version's cost is its per-call overhead on arrays of a few entries, the kernel's is the
arithmetic. Operations follow the reference's order, so results agree to a few units in the
last place (transcendental functions may round differently); every row is computed by the same
code whatever the batch, so a batch equals its rows evaluated one by one, bit for bit.

The plant's constants are gathered by :func:`pack_model` in a :class:`F15KernelModel` (named
arrays; the scalars in one vector at the offsets ``S_*``) and handed to the kernels flattened
by :func:`flatten_model` into one float and one integer array: numba's dispatcher types each
array argument in C but a tuple in Python, so two arguments cost ~0.3 us where twelve cost ~2.

Entry points (each batched over rows; ``u`` and ``p`` may have one row, used for every row;
results go to arrays the caller allocates, which is cheaper than returning new ones):

* :func:`evaluate_rows` -- state derivative and the flight variables (``f``, ``outputs``);
* :func:`advance_rows` -- ``steps`` RK4 steps with the quaternion renormalised after each, then
  optionally the measurement function at the end state (``step``, ``h`` and both fused).
"""

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from tether_env.physics.atmosphere import (
    _LAPSE,
    _P_TROPOPAUSE,
    _T_TROPOPAUSE,
    _TROPOPAUSE_FT,
    EARTH_RADIUS_FT,
    G0,
    GAMMA,
    P0,
    R_AIR,
    T0,
)
from tether_env.physics.earth import apparent_gravity, transport_rate

__all__ = [
    "AUXILIARY_NAMES",
    "F15KernelModel",
    "advance_rows",
    "evaluate_rows",
    "flatten_model",
    "pack_model",
]

# Offsets into F15KernelModel.scalars.
S_MASS, S_GRAVITY, S_WING_AREA, S_SPAN, S_CHORD, S_CLDE, S_STABILATOR_ARM = range(7)
S_THRUST, S_ENGINE_TAU = 7, 8
S_AERO_ARM = 9  # 3 entries: body-axis arm of the aerodynamic reference point
S_ENGINE_ARMS = 12  # 2 x 3 entries, row-major
S_INERTIA = 18  # 3 x 3, row-major
S_INERTIA_INV = 27  # 3 x 3, row-major
S_SURFACE_MIN, S_SURFACE_MAX, S_SURFACE_RATE, S_SURFACE_TAU = 36, 40, 44, 48  # 4 each
S_ROTATING_EARTH = 52  # 1.0: JSBSim's gravity and Earth rotation, 0.0: constant gravity
S_ORIGIN = 53  # 4 entries: tether_env.physics.earth.origin of the start latitude
S_EARTH_RATE = 57  # 2 entries: north and down components of the Earth's rotation
S_RADII = 59  # 3 entries: tether_env.physics.earth.radii of the start latitude
N_SCALARS = 62

AUXILIARY_NAMES = (
    "airspeed", "alpha", "beta", "mach", "qbar", "alpha_dot",
    "specific_force_x", "specific_force_y", "specific_force_z",
    "thrust_left", "thrust_right", "roll", "pitch", "yaw",
)  # fmt: skip
"""Columns of the auxiliary array of :func:`evaluate_rows`."""
N_AUXILIARY = len(AUXILIARY_NAMES)
N_STATE, N_MEASUREMENT = 19, 13
N_BASE_VARIABLES = 14  # the flight variables before the ground-effect functions
N_GROUPS = 12  # six axes, static and per unit alpha rate
_DRAG, _SIDE, _LIFT, _ROLL, _PITCH, _YAW = range(6)
_PRESSURE_EXPONENT = G0 / (_LAPSE * R_AIR)

_JIT = {"cache": True, "error_model": "numpy"}  # IEEE results (inf, nan), no Python exceptions
# The reference's formula compiled for one row: one source for both.
_apparent_gravity = njit(**_JIT)(apparent_gravity)
_transport_rate = njit(**_JIT)(transport_rate)


class F15KernelModel(NamedTuple):
    """Constants of one plant in the layout of the kernels (all C-contiguous).

    Attributes
    ----------
    scalars : ndarray, shape (N_SCALARS,)
        Mass, gravity, geometry, thrust, time constants, arms, inertia, surface limits, the
        gravity model and its Earth (``S_*``).
    table : ndarray, shape (n_alpha, n_mach, n_coefficients)
        Aerodynamic tables on the union grid, coefficients sorted by group.
    alpha_grid, mach_grid : ndarray
        Breakpoints of ``table``.
    factor : ndarray, shape (n_coefficients,)
        Constant factor of each coefficient (value, scale, reference length, wing area).
    variables : ndarray of int64, shape (n_factors, n_coefficients)
        Flight-variable indices multiplying each coefficient.
    group : ndarray of int64, shape (n_coefficients,)
        Axis of each coefficient, plus 6 for the per-unit-alpha-rate terms.
    function_grid, function_table : ndarray
        Ground-effect functions of altitude / span, resampled on one grid.
    engine_table : ndarray, shape (n_mach, n_altitude, 2)
        Idle and military thrust tables.
    engine_mach, engine_altitude : ndarray
        Breakpoints of ``engine_table``.
    """

    scalars: np.ndarray
    table: np.ndarray
    alpha_grid: np.ndarray
    mach_grid: np.ndarray
    factor: np.ndarray
    variables: np.ndarray
    group: np.ndarray
    function_grid: np.ndarray
    function_table: np.ndarray
    engine_table: np.ndarray
    engine_mach: np.ndarray
    engine_altitude: np.ndarray


def pack_model(plant) -> F15KernelModel:
    """Gather the constants of an :class:`~tether_env.physics.f15.F15Plant` for the kernels.

    Parameters
    ----------
    plant : F15Plant
        A constructed plant; its precomputed (sorted, scaled) arrays are reused as they are, so
        the kernel and the numpy reference share every constant.
    """
    d, prm = plant.data, plant.params
    scalars = np.zeros(N_SCALARS)
    scalars[S_MASS] = plant._mass
    scalars[S_GRAVITY] = prm.gravity_fps2
    scalars[S_WING_AREA] = d.wing_area
    scalars[S_SPAN] = d.span
    scalars[S_CHORD] = d.chord
    scalars[S_CLDE] = plant._clde
    scalars[S_STABILATOR_ARM] = prm.stabilator_arm_ft
    scalars[S_THRUST] = d.engine.mil_thrust_lbf * prm.thrust_scale
    scalars[S_ENGINE_TAU] = prm.engine_time_constant
    scalars[S_AERO_ARM : S_AERO_ARM + 3] = plant._aero_arm
    scalars[S_ENGINE_ARMS : S_ENGINE_ARMS + 6] = plant._engine_arms.ravel()
    scalars[S_INERTIA : S_INERTIA + 9] = plant._inertia.ravel()
    scalars[S_INERTIA_INV : S_INERTIA_INV + 9] = plant._inertia_inv.ravel()
    scalars[S_SURFACE_MIN : S_SURFACE_MIN + 4] = plant.surface_min
    scalars[S_SURFACE_MAX : S_SURFACE_MAX + 4] = plant.surface_max
    scalars[S_SURFACE_RATE : S_SURFACE_RATE + 4] = plant.surface_rate
    scalars[S_SURFACE_TAU : S_SURFACE_TAU + 4] = plant._tau_col[:, 0]
    scalars[S_ROTATING_EARTH] = float(prm.gravity_model == "jsbsim")
    scalars[S_ORIGIN : S_ORIGIN + 4] = plant._earth_origin
    scalars[S_EARTH_RATE : S_EARTH_RATE + 2] = plant._earth_rate
    scalars[S_RADII : S_RADII + 3] = plant._earth_radii
    group = np.zeros(len(plant._coefficient_order), dtype=np.int64)
    starts = list(plant._group_starts) + [len(group)]
    for g, start, stop in zip(plant._groups, starts[:-1], starts[1:], strict=True):
        group[start:stop] = g

    def contiguous(a, dtype=np.float64):
        return np.ascontiguousarray(a, dtype=dtype)

    return F15KernelModel(
        scalars=scalars,
        table=contiguous(plant._table),
        alpha_grid=contiguous(d.aero.alpha_grid),
        mach_grid=contiguous(d.aero.mach_grid),
        factor=contiguous(plant._coefficient_factor[:, 0]),
        variables=contiguous(plant._variables, np.int64),
        group=group,
        function_grid=contiguous(plant._function_grid),
        function_table=contiguous(plant._function_table.reshape(-1, len(plant._function_grid))),
        engine_table=contiguous(plant._engine_table),
        engine_mach=contiguous(d.engine.mach),
        engine_altitude=contiguous(d.engine.altitude_ft),
    )


_FLOAT_FIELDS = (
    "table", "alpha_grid", "mach_grid", "factor", "function_grid", "function_table",
    "engine_table", "engine_mach", "engine_altitude",
)  # fmt: skip
# layout: 8 sizes, then the offset of each float field in values, then variables and group
_L_SIZES, _L_OFFSETS = 0, 8
_L_INTS = _L_OFFSETS + len(_FLOAT_FIELDS)


def flatten_model(model: F15KernelModel) -> tuple[np.ndarray, np.ndarray]:
    """(values, layout): every float array of ``model`` in one vector (the scalars first) and
    the sizes, offsets and integer arrays in another; :func:`_views` undoes it in a kernel.

    Parameters
    ----------
    model : F15KernelModel
    """
    n_alpha, n_mach, n_coefficients = model.table.shape
    sizes = [
        n_alpha, n_mach, n_coefficients, model.variables.shape[0], model.function_table.shape[0],
        model.function_grid.size, model.engine_mach.size, model.engine_altitude.size,
    ]  # fmt: skip
    parts, offsets, offset = [model.scalars], [], model.scalars.size
    for name in _FLOAT_FIELDS:
        field = getattr(model, name).ravel()
        parts.append(field)
        offsets.append(offset)
        offset += field.size
    layout = np.concatenate(
        [np.array(sizes + offsets, dtype=np.int64), model.variables.ravel(), model.group]
    )
    return np.concatenate(parts), layout


@njit(**_JIT)
def _views(values, layout):
    """The fields of the F15KernelModel behind (values, layout), as views, in field order."""
    n_alpha, n_mach, n_coefficients = layout[0], layout[1], layout[2]
    n_factors, n_functions, n_grid = layout[3], layout[4], layout[5]
    n_engine_mach, n_engine_altitude = layout[6], layout[7]
    o = layout[_L_OFFSETS : _L_OFFSETS + 9]
    table = values[o[0] : o[0] + n_alpha * n_mach * n_coefficients]
    function_table = values[o[5] : o[5] + n_functions * n_grid]
    engine_table = values[o[6] : o[6] + n_engine_mach * n_engine_altitude * 2]
    start = _L_INTS + n_factors * n_coefficients
    return (
        values[:N_SCALARS],
        table.reshape((n_alpha, n_mach, n_coefficients)),
        values[o[1] : o[1] + n_alpha],
        values[o[2] : o[2] + n_mach],
        values[o[3] : o[3] + n_coefficients],
        layout[_L_INTS:start].reshape((n_factors, n_coefficients)),
        layout[start : start + n_coefficients],
        values[o[4] : o[4] + n_grid],
        function_table.reshape((n_functions, n_grid)),
        engine_table.reshape((n_engine_mach, n_engine_altitude, 2)),
        values[o[7] : o[7] + n_engine_mach],
        values[o[8] : o[8] + n_engine_altitude],
    )


# ---------------------------------------------------------------------- scalar building blocks
@njit(**_JIT)
def _clip(x, low, high):
    """min(max(x, low), high) that keeps a NaN (as numpy's minimum/maximum do)."""
    if x < low:
        return low
    if x > high:
        return high
    return x


@njit(**_JIT)
def _lookup(grid, x):
    """Cell index and clamped weight of x in a sorted grid (numpy's searchsorted, side right)."""
    lo, hi = 0, grid.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if grid[mid] <= x:
            lo = mid + 1
        else:
            hi = mid
    i = min(max(lo - 1, 0), grid.shape[0] - 2)
    weight = (x - grid[i]) / (grid[i + 1] - grid[i])
    return i, _clip(weight, 0.0, 1.0)


@njit(**_JIT)
def _isa(altitude):
    """Density and speed of sound of the standard atmosphere (see :func:`atmosphere.isa`)."""
    geopotential = EARTH_RADIUS_FT * altitude / (EARTH_RADIUS_FT + altitude)
    if geopotential <= _TROPOPAUSE_FT:
        temperature = T0 - _LAPSE * geopotential
        pressure = P0 * (temperature / T0) ** _PRESSURE_EXPONENT
    else:
        temperature = T0 - _LAPSE * _TROPOPAUSE_FT
        pressure = _P_TROPOPAUSE * math.exp(
            -G0 * (geopotential - _TROPOPAUSE_FT) / (R_AIR * _T_TROPOPAUSE)
        )
    return pressure / (R_AIR * temperature), math.sqrt(GAMMA * R_AIR * temperature)


@njit(**_JIT)
def _euler(q0, q1, q2, q3):
    """Roll, pitch, yaw of a body-to-NED quaternion (see :func:`f15.euler_from_quaternion`)."""
    roll = math.atan2(2 * (q0 * q1 + q2 * q3), 1 - 2 * (q1 * q1 + q2 * q2))
    pitch = math.asin(_clip(2 * (q0 * q2 - q3 * q1), -1.0, 1.0))
    yaw = math.atan2(2 * (q0 * q3 + q1 * q2), 1 - 2 * (q2 * q2 + q3 * q3))
    return roll, pitch, yaw


@njit(**_JIT)
def _bilinear_at(table, i, j, k, wx, wy):
    """Bilinear interpolation of table[..., k] in cell (i, j) at weights (wx, wy)."""
    t00, t10 = table[i, j, k], table[i + 1, j, k]
    t01, t11 = table[i, j + 1, k], table[i + 1, j + 1, k]
    low = t00 + wx * (t10 - t00)
    high = t01 + wx * (t11 - t01)
    return low + wy * (high - low)


# ---------------------------------------------------------------------- the model, one row
@njit(**_JIT)
def _aero_groups(alpha, mach, qbar, variables, model, groups):
    """Sum of the coefficients of each of the 12 groups into ``groups`` (reference order)."""
    table, factor, indices, group = model[1], model[4], model[5], model[6]
    i, wx = _lookup(model[2], alpha)
    j, wy = _lookup(model[3], mach)
    groups[:] = 0.0
    for c in range(factor.shape[0]):
        value = _bilinear_at(table, i, j, c, wx, wy) * factor[c] * qbar
        product = variables[indices[0, c]]
        for k in range(1, indices.shape[0]):
            product = product * variables[indices[k, c]]
        groups[group[c]] += value * product


@njit(**_JIT)
def _derivative(x, u, p, model, variables, groups, xdot, aux):
    """State derivative of one row into ``xdot`` (19,), flight variables into ``aux`` (11+,).

    ``variables`` (n_variables,) and ``groups`` (12,) are work space.
    """
    s = model[0]
    uu, vv, ww = x[3], x[4], x[5]
    q0, q1, q2, q3 = x[6], x[7], x[8], x[9]
    pp, qq, rr = x[10], x[11], x[12]
    altitude = x[2]
    for k in range(4):
        target = _clip(p[k] * u[k] + p[4 + k], s[S_SURFACE_MIN + k], s[S_SURFACE_MAX + k])
        limit = s[S_SURFACE_RATE + k]
        xdot[15 + k] = _clip((target - x[15 + k]) / s[S_SURFACE_TAU + k], -limit, limit)
    throttle = _clip(u[4], 0.0, 1.0)
    xdot[13] = (throttle - x[13]) / s[S_ENGINE_TAU]
    xdot[14] = (throttle - x[14]) / s[S_ENGINE_TAU]

    density, sound_speed = _isa(altitude)
    uw2 = uu * uu + ww * ww
    speed = math.sqrt(uw2 + vv * vv)
    alpha = 2.0 * math.atan(ww / (math.sqrt(uw2) + uu))
    beta = math.asin(vv / speed)
    mach = speed / sound_speed
    qbar = 0.5 * density * speed * speed
    left, right = x[15], x[16]
    span, chord = s[S_SPAN], s[S_CHORD]
    variables[0] = 1.0
    variables[1] = alpha
    variables[2] = beta
    variables[3] = abs(beta)
    variables[4] = mach
    variables[5] = 0.5 * (left + right)
    variables[6] = 0.5 * (abs(left) + abs(right))
    variables[7] = x[17]
    variables[8] = x[18]
    variables[9] = chord / (2.0 * speed)
    variables[10] = span / (2.0 * speed)
    variables[11] = pp
    variables[12] = qq
    variables[13] = rr
    function_grid, function_table = model[7], model[8]
    if function_table.shape[0] > 0:
        i, weight = _lookup(function_grid, altitude / span)
        for k in range(function_table.shape[0]):
            low = function_table[k, i]
            variables[N_BASE_VARIABLES + k] = low + weight * (function_table[k, i + 1] - low)

    _aero_groups(alpha, mach, qbar, variables, model, groups)
    lift_kept = 1.0 - p[8]
    groups[_LIFT] *= lift_kept
    groups[_LIFT + 6] *= lift_kept
    groups[_ROLL] += (
        qbar
        * s[S_WING_AREA]
        * (span * p[9] + 0.5 * s[S_CLDE] * (left - right) * s[S_STABILATOR_ARM])
    )

    ca, sa, cb, sb = math.cos(alpha), math.sin(alpha), math.cos(beta), math.sin(beta)
    ax, ay, az = s[S_AERO_ARM], s[S_AERO_ARM + 1], s[S_AERO_ARM + 2]
    # index 0: static terms, 1: per unit alpha rate
    fx0 = fy0 = fz0 = mx0 = my0 = mz0 = 0.0
    fx1 = fy1 = fz1 = mx1 = my1 = mz1 = 0.0
    for k in range(2):
        o = 6 * k
        drag, side, lift = groups[o + _DRAG], groups[o + _SIDE], groups[o + _LIFT]
        fx = -drag * (ca * cb) - side * (ca * sb) + lift * sa
        fy = -drag * sb + side * cb
        fz = -drag * (sa * cb) - side * (sa * sb) - lift * ca
        mx = groups[o + _ROLL] + ay * fz - az * fy
        my = groups[o + _PITCH] + az * fx - ax * fz
        mz = groups[o + _YAW] + ax * fy - ay * fx
        if k == 0:
            fx0, fy0, fz0, mx0, my0, mz0 = fx, fy, fz, mx, my, mz
        else:
            fx1, fy1, fz1, mx1, my1, mz1 = fx, fy, fz, mx, my, mz

    engine_table = model[9]
    i, wx = _lookup(model[10], mach)
    j, wy = _lookup(model[11], altitude)
    idle = _bilinear_at(engine_table, i, j, 0, wx, wy)
    mil = _bilinear_at(engine_table, i, j, 1, wx, wy)
    thrust0 = s[S_THRUST] * (idle + (1.0 - idle) * mil * (x[13] * x[13]))
    thrust1 = s[S_THRUST] * (idle + (1.0 - idle) * mil * (x[14] * x[14]))
    total_thrust = thrust0 + thrust1

    # Body components of the local north and down (rows of the body-to-NED matrix).
    north_x = q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3
    north_y = 2 * (q1 * q2 - q0 * q3)
    north_z = 2 * (q1 * q3 + q0 * q2)
    down_x = 2 * (q1 * q3 - q0 * q2)
    down_y = 2 * (q2 * q3 + q0 * q1)
    down_z = q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3
    rotating_earth = s[S_ROTATING_EARTH] != 0.0
    if not rotating_earth:
        g = s[S_GRAVITY]
        gx, gy, gz = g * down_x, g * down_y, g * down_z
        cor_x = qq * ww - rr * vv
        cor_y = rr * uu - pp * ww
        cor_z = pp * vv - qq * uu
    else:
        o = S_ORIGIN
        g_north, g_down = _apparent_gravity(altitude, s[o], s[o + 1], s[o + 2], s[o + 3])
        gx = g_north * north_x + g_down * down_x
        gy = g_north * north_y + g_down * down_y
        gz = g_north * north_z + g_down * down_z
        earth_north, earth_down = s[S_EARTH_RATE], s[S_EARTH_RATE + 1]
        wx = pp + 2 * (earth_north * north_x + earth_down * down_x)
        wy = qq + 2 * (earth_north * north_y + earth_down * down_y)
        wz = rr + 2 * (earth_north * north_z + earth_down * down_z)
        cor_x = wy * ww - wz * vv
        cor_y = wz * uu - wx * ww
        cor_z = wx * vv - wy * uu
    m = s[S_MASS]
    ax_static = (fx0 + total_thrust) / m + gx - cor_x
    az_static = fz0 / m + gz - cor_z
    alpha_dot = (uu * az_static - ww * ax_static) / (uw2 - (uu * fz1 - ww * fx1) / m)
    force_x = fx0 + total_thrust + alpha_dot * fx1
    force_y = fy0 + alpha_dot * fy1
    force_z = fz0 + alpha_dot * fz1
    arm = S_ENGINE_ARMS
    moment_x = mx0 + alpha_dot * mx1
    moment_y = my0 + alpha_dot * my1 + s[arm + 2] * thrust0 + s[arm + 5] * thrust1
    moment_z = mz0 + alpha_dot * mz1 - s[arm + 1] * thrust0 - s[arm + 4] * thrust1
    ii, iv = S_INERTIA, S_INERTIA_INV
    h0 = s[ii] * pp + s[ii + 1] * qq + s[ii + 2] * rr
    h1 = s[ii + 3] * pp + s[ii + 4] * qq + s[ii + 5] * rr
    h2 = s[ii + 6] * pp + s[ii + 7] * qq + s[ii + 8] * rr
    net_x = moment_x - (qq * h2 - rr * h1)
    net_y = moment_y - (rr * h0 - pp * h2)
    net_z = moment_z - (pp * h1 - qq * h0)

    c1 = q2 * ww - q3 * vv
    c2 = q3 * uu - q1 * ww
    c3 = q1 * vv - q2 * uu
    xdot[0] = uu + 2 * (q0 * c1 + q2 * c3 - q3 * c2)
    xdot[1] = vv + 2 * (q0 * c2 + q3 * c1 - q1 * c3)
    xdot[2] = -(ww + 2 * (q0 * c3 + q1 * c2 - q2 * c1))
    level_p, level_q, level_r = pp, qq, rr
    if rotating_earth:
        o = S_RADII
        rho_n, rho_e, rho_d = _transport_rate(xdot[0], xdot[1], altitude, s[o], s[o + 1], s[o + 2])
        east_x = 2 * (q1 * q2 + q0 * q3)
        east_y = q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3
        east_z = 2 * (q2 * q3 - q0 * q1)
        level_p = pp - (rho_n * north_x + rho_e * east_x + rho_d * down_x)
        level_q = qq - (rho_n * north_y + rho_e * east_y + rho_d * down_y)
        level_r = rr - (rho_n * north_z + rho_e * east_z + rho_d * down_z)
    xdot[3] = force_x / m + gx - cor_x
    xdot[4] = force_y / m + gy - cor_y
    xdot[5] = force_z / m + gz - cor_z
    xdot[6] = -0.5 * (level_p * q1 + level_q * q2 + level_r * q3)
    xdot[7] = 0.5 * (level_p * q0 + level_r * q2 - level_q * q3)
    xdot[8] = 0.5 * (level_q * q0 - level_r * q1 + level_p * q3)
    xdot[9] = 0.5 * (level_r * q0 + level_q * q1 - level_p * q2)
    xdot[10] = s[iv] * net_x + s[iv + 1] * net_y + s[iv + 2] * net_z
    xdot[11] = s[iv + 3] * net_x + s[iv + 4] * net_y + s[iv + 5] * net_z
    xdot[12] = s[iv + 6] * net_x + s[iv + 7] * net_y + s[iv + 8] * net_z

    aux[0] = speed
    aux[1] = alpha
    aux[2] = beta
    aux[3] = mach
    aux[4] = qbar
    aux[5] = alpha_dot
    aux[6] = force_x / m
    aux[7] = force_y / m
    aux[8] = force_z / m
    aux[9] = thrust0
    aux[10] = thrust1


@njit(**_JIT)
def _work(model):
    """Work space of :func:`_derivative`: variables, groups."""
    n_variables = N_BASE_VARIABLES + model[8].shape[0]
    return np.empty(n_variables), np.empty(N_GROUPS)


@njit(**_JIT)
def _check_rows(x, u, p):
    rows = x.shape[0]
    if u.shape[0] != 1 and u.shape[0] != rows or p.shape[0] != 1 and p.shape[0] != rows:
        raise ValueError("u and p must have one row or as many rows as x")
    return rows


# ---------------------------------------------------------------------- entry points
@njit(**_JIT)
def evaluate_rows(x, u, p, xdot, aux, values, layout):
    """State derivatives into ``xdot`` (K, 19), flight variables into ``aux`` (K, 14, in the
    order of :data:`AUXILIARY_NAMES`).

    Parameters
    ----------
    x : ndarray, shape (K, 19)
    u : ndarray, shape (K, 5) or (1, 5)
    p : ndarray, shape (K, 10) or (1, 10)
    xdot, aux : ndarray
        Outputs, C-contiguous.
    values, layout : ndarray
        The plant's constants from :func:`flatten_model`.
    """
    rows = _check_rows(x, u, p)
    model = _views(values, layout)
    variables, groups = _work(model)
    for k in range(rows):
        ur = u[k] if u.shape[0] > 1 else u[0]
        pr = p[k] if p.shape[0] > 1 else p[0]
        _derivative(x[k], ur, pr, model, variables, groups, xdot[k], aux[k])
        aux[k, 11], aux[k, 12], aux[k, 13] = _euler(x[k, 6], x[k, 7], x[k, 8], x[k, 9])


@njit(**_JIT)
def advance_rows(x, u, p, dt, steps, x_next, y, values, layout):
    """``steps`` RK4 steps of ``dt`` with u and p held into ``x_next``, then the measurements
    at the end state into ``y`` unless it has no columns.

    Each step is the reference's classical RK4 followed by the renormalisation of the
    quaternion; the measurement is the reference's ``h`` at the final state.

    Parameters
    ----------
    x : ndarray, shape (K, 19)
    u : ndarray, shape (K, 5) or (1, 5)
    p : ndarray, shape (K, 10) or (1, 10)
    dt : float
    steps : int
        RK4 steps (0 for the measurement of x itself).
    x_next : ndarray, shape (K, 19)
    y : ndarray, shape (K, 13) or (K, 0)
    values, layout : ndarray
        The plant's constants from :func:`flatten_model`.
    """
    rows = _check_rows(x, u, p)
    model = _views(values, layout)
    variables, groups = _work(model)
    k1, k2, k3, k4 = np.empty(N_STATE), np.empty(N_STATE), np.empty(N_STATE), np.empty(N_STATE)
    stage, aux = np.empty(N_STATE), np.empty(N_AUXILIARY)
    half, sixth = 0.5 * dt, dt / 6.0
    measure = y.shape[1] > 0
    for k in range(rows):
        ur = u[k] if u.shape[0] > 1 else u[0]
        pr = p[k] if p.shape[0] > 1 else p[0]
        xr = x_next[k]
        xr[:] = x[k]
        for _ in range(steps):
            _derivative(xr, ur, pr, model, variables, groups, k1, aux)
            for i in range(N_STATE):
                stage[i] = xr[i] + half * k1[i]
            _derivative(stage, ur, pr, model, variables, groups, k2, aux)
            for i in range(N_STATE):
                stage[i] = xr[i] + half * k2[i]
            _derivative(stage, ur, pr, model, variables, groups, k3, aux)
            for i in range(N_STATE):
                stage[i] = xr[i] + dt * k3[i]
            _derivative(stage, ur, pr, model, variables, groups, k4, aux)
            for i in range(N_STATE):
                xr[i] = xr[i] + sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            norm = math.sqrt(xr[6] * xr[6] + xr[7] * xr[7] + xr[8] * xr[8] + xr[9] * xr[9])
            for i in range(6, 10):
                xr[i] = xr[i] / norm
        if measure:
            _derivative(xr, ur, pr, model, variables, groups, k1, aux)
            yr = y[k]
            yr[0], yr[1], yr[2] = aux[0], aux[1], aux[2]
            yr[3], yr[4], yr[5] = xr[10], xr[11], xr[12]
            yr[6], yr[7], yr[8] = _euler(xr[6], xr[7], xr[8], xr[9])
            yr[9] = xr[2]
            yr[10], yr[11], yr[12] = aux[6], aux[7], aux[8]
