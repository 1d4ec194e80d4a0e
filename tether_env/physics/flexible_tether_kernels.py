"""Compiled (numba) integrator loop of the lumped-mass flexible tether.

The same model and integrators as the numpy reference in
:class:`tether_env.physics.flexible_tether.FlexibleTether` (``_accelerations``, ``_verlet``,
``_rk4``, ``_capture``), written as scalar loops over the beads on real coordinates: the
reference's cost is numpy's per-call overhead (~20-30 us per force evaluation at 5 beads), the
kernel's is the arithmetic. The kernel takes and returns the class's packed complex state
vectors (``[x + i y, (z)]``, see :meth:`FlexibleTether.pack`) so the class keeps one layout.

Constants travel in one vector at the offsets ``P_*`` (see :func:`pack_parameters`).
"""

import math

import numpy as np
from numba import njit

__all__ = ["accelerations", "integrate", "pack_parameters", "segment_tensions"]

P_STIFFNESS, P_DAMPING, P_REST, P_RADIUS, P_INV_RADIUS2, P_TWO_OVER_RADIUS, P_CAPTURE2 = range(7)
N_PARAMETERS = 7

_JIT = {"cache": True, "error_model": "numpy"}  # IEEE results (inf, nan), no Python exceptions


def pack_parameters(tether) -> np.ndarray:
    """Constants of a :class:`~tether_env.physics.flexible_tether.FlexibleTether` for the kernels.

    Parameters
    ----------
    tether : FlexibleTether
        A constructed model; its own derived constants are copied, so the kernel and the
        reference share every value.
    """
    values = np.empty(N_PARAMETERS)
    values[P_STIFFNESS] = tether.stiffness
    values[P_DAMPING] = tether.damping
    values[P_REST] = tether.rest_length
    values[P_RADIUS] = tether.radius
    values[P_INV_RADIUS2] = tether._inverse_radius_squared
    values[P_TWO_OVER_RADIUS] = tether._two_over_radius
    values[P_CAPTURE2] = tether.capture_radius**2
    return values


@njit(**_JIT)
def _accelerations(p, v, nodes, dim, tension, inv_mass, hill, c, work, a):
    """Node accelerations into ``a`` (3, >= nodes) from node coordinates ``p``, ``v`` (3, >=
    nodes; column 0 the deployer).

    ``inv_mass`` holds the deployed beads' inverse masses; ``work`` (3, >= nodes) is space for
    the element pulls (x, y, z) and is overwritten.
    """
    px, py, pz, vx, vy, vz = p[0], p[1], p[2], v[0], v[1], v[2]
    stiffness, damping, rest = c[P_STIFFNESS], c[P_DAMPING], c[P_REST]
    for i in range(nodes - 1):  # element i joins node i to node i + 1; element 0 is the reel
        ex, ey = px[i + 1] - px[i], py[i + 1] - py[i]
        wx, wy = vx[i + 1] - vx[i], vy[i + 1] - vy[i]
        ez = 0.0
        if dim == 3:
            ez = pz[i + 1] - pz[i]
            length = math.sqrt((ex * ex + ey * ey) + ez * ez)
            speed = (ex * wx + ey * wy) + ez * (vz[i + 1] - vz[i])
        else:
            length = math.hypot(ex, ey)
            speed = ex * wx + ey * wy
        if i == 0:
            force = tension / length
        else:
            stretch = length - rest
            force = stiffness * stretch + damping * (speed / length)
            if force < 0.0:  # keeps a NaN, as numpy's maximum does
                force = 0.0
            if not stretch > 0.0:
                force = force * 0.0
            force = force / (length * rest)
        work[0, i], work[1, i], work[2, i] = force * ex, force * ey, force * ez
    last = nodes - 1
    work[0, last] = work[1, last] = work[2, last] = 0.0
    a[0, 0] = a[1, 0] = a[2, 0] = 0.0
    radius = c[P_RADIUS]
    for j in range(1, nodes):
        m = inv_mass[j - 1]
        x, y = px[j], py[j]
        ax = (work[0, j] - work[0, j - 1]) * m + 2.0 * vy[j]  # Coriolis: (2 y', -2 x')
        ay = (work[1, j] - work[1, j - 1]) * m - 2.0 * vx[j]
        az = 0.0
        z = pz[j] if dim == 3 else 0.0
        if dim == 3:
            az = (work[2, j] - work[2, j - 1]) * m - z
        if hill:
            ax += 3.0 * x
        else:
            r2 = x * x + y * y
            if dim == 3:
                r2 += z * z
            delta = r2 * c[P_INV_RADIUS2]
            delta += c[P_TWO_OVER_RADIUS] * x
            g = math.expm1(math.log1p(delta) * -1.5)
            ax -= (x + radius) * g
            ay -= y * g
            if dim == 3:
                az -= z * g
        a[0, j], a[1, j], a[2, j] = ax, ay, az


@njit(**_JIT)
def _unpack(packed, nodes, dim, out):
    """Packed complex state -> coordinates ``out`` (3, >= nodes); z = 0 in-plane."""
    for i in range(nodes):
        out[0, i] = packed[i].real
        out[1, i] = packed[i].imag
        out[2, i] = packed[nodes + i].real if dim == 3 else 0.0


@njit(**_JIT)
def _pack(coordinates, nodes, dim):
    """Coordinates (3, >= nodes) -> packed complex state (inverse of :func:`_unpack`)."""
    packed = np.zeros(nodes * (dim - 1), dtype=np.complex128)
    for i in range(nodes):
        packed[i] = complex(coordinates[0, i], coordinates[1, i])
        if dim == 3:
            packed[nodes + i] = coordinates[2, i]
    return packed


@njit(**_JIT)
def _record(rigid, column, p, v, nodes, dim):
    """The subsatellite's rigid-equivalent state (theta, theta', Lambda, Lambda') into
    ``rigid[:, column]`` (see :func:`flexible_tether.rigid_equivalent`)."""
    tip = nodes - 1
    x, y, vx, vy = p[0, tip], p[1, tip], v[0, tip], v[1, tip]
    planar2 = x * x + y * y
    r2, radial = planar2, x * vx + y * vy
    if dim == 3:
        r2 += p[2, tip] * p[2, tip]
        radial += p[2, tip] * v[2, tip]
    r = math.sqrt(r2)
    rigid[0, column] = math.atan2(y, x)
    rigid[1, column] = (x * vy - y * vx) / planar2
    rigid[2, column] = r
    rigid[3, column] = radial / r


@njit(**_JIT)
def _capture(p, v, nodes, dim, capture2):
    """Remove node 1 (the first bead) when within the capture radius, never the subsatellite.

    Returns True when a bead was taken in (``p`` and ``v`` are then shifted down one node).
    """
    if nodes <= 2:
        return False
    distance2 = p[0, 1] * p[0, 1] + p[1, 1] * p[1, 1]
    if dim == 3:
        distance2 += p[2, 1] * p[2, 1]
    if not distance2 < capture2:
        return False
    for i in range(1, nodes - 1):
        for k in range(3):
            p[k, i] = p[k, i + 1]
            v[k, i] = v[k, i + 1]
    return True


@njit(**_JIT)
def segment_tensions(p_packed, v_packed, nodes, dim, c):
    """Tensions of the elastic segments from the deployer out, shape (nodes - 2,)."""
    n = max(nodes - 2, 0)
    tensions = np.empty(n)
    rest = c[P_REST]
    for s in range(n):
        i = s + 1
        e, w = p_packed[i + 1] - p_packed[i], v_packed[i + 1] - v_packed[i]
        stretch_rate = e.real * w.real + e.imag * w.imag
        length2 = e.real * e.real + e.imag * e.imag
        if dim == 3:
            ez = p_packed[nodes + i + 1].real - p_packed[nodes + i].real
            stretch_rate += ez * (v_packed[nodes + i + 1].real - v_packed[nodes + i].real)
            length2 += ez * ez
        length = math.sqrt(length2)
        strain = length / rest - 1.0
        strain_rate = stretch_rate / (length * rest)
        tension = c[P_STIFFNESS] * strain + c[P_DAMPING] * strain_rate
        if tension < 0.0:
            tension = 0.0
        tensions[s] = tension if strain > 0.0 else tension * 0.0
    return tensions


@njit(**_JIT)
def accelerations(p_packed, v_packed, masses, dim, tension, hill, c):
    """Packed node accelerations (row 0, the deployer, zero) at packed positions and velocities.

    Parameters are those of :func:`integrate`.
    """
    nodes = masses.shape[0] + 1
    p, v = np.zeros((3, nodes)), np.zeros((3, nodes))
    _unpack(p_packed, nodes, dim, p)
    _unpack(v_packed, nodes, dim, v)
    work, a = np.empty((3, nodes)), np.empty((3, nodes))
    _accelerations(p, v, nodes, dim, tension, 1.0 / masses, hill, c, work, a)
    return _pack(a, nodes, dim)


@njit(**_JIT)
def _rk4(p, v, nodes, dim, tension, h, steps, inv_mass, hill, rigid, c):
    """Classical RK4 on the node coordinates, in place; returns the beads reeled in."""
    record = rigid.shape[1] > 0
    work, a = np.empty((3, nodes)), np.empty((3, nodes))
    a2, a3, a4 = np.empty((3, nodes)), np.empty((3, nodes)), np.empty((3, nodes))
    p2, v2 = np.empty((3, nodes)), np.empty((3, nodes))
    p3, v3 = np.empty((3, nodes)), np.empty((3, nodes))
    p4, v4 = np.empty((3, nodes)), np.empty((3, nodes))
    half, sixth = 0.5 * h, h / 6.0
    reeled = 0
    for step in range(steps):
        n = nodes - reeled
        im = inv_mass[reeled:]
        _accelerations(p, v, n, dim, tension, im, hill, c, work, a)
        _axpy(p, half, v, p2, n)
        _axpy(v, half, a, v2, n)
        _accelerations(p2, v2, n, dim, tension, im, hill, c, work, a2)
        _axpy(p, half, v2, p3, n)
        _axpy(v, half, a2, v3, n)
        _accelerations(p3, v3, n, dim, tension, im, hill, c, work, a3)
        _axpy(p, h, v3, p4, n)
        _axpy(v, h, a3, v4, n)
        _accelerations(p4, v4, n, dim, tension, im, hill, c, work, a4)
        if record:
            _record(rigid, 4 * step, p, v, n, dim)
            _record(rigid, 4 * step + 1, p2, v2, n, dim)
            _record(rigid, 4 * step + 2, p3, v3, n, dim)
            _record(rigid, 4 * step + 3, p4, v4, n, dim)
        for k in range(3):
            for i in range(n):
                p[k, i] = p[k, i] + sixth * (v[k, i] + 2.0 * (v2[k, i] + v3[k, i]) + v4[k, i])
                v[k, i] = v[k, i] + sixth * (a[k, i] + 2.0 * (a2[k, i] + a3[k, i]) + a4[k, i])
        if _capture(p, v, n, dim, c[P_CAPTURE2]):
            reeled += 1
    return reeled


@njit(**_JIT)
def _axpy(x, alpha, y, out, nodes):
    """out = x + alpha y on the first ``nodes`` columns."""
    for k in range(3):
        for i in range(nodes):
            out[k, i] = x[k, i] + alpha * y[k, i]


@njit(**_JIT)
def _verlet(p, v, nodes, dim, tension, h, steps, inv_mass, hill, rigid, c):
    """Velocity Verlet, the velocity-dependent forces at the predicted velocity, in place;
    returns the beads reeled in."""
    record = rigid.shape[1] > 0
    work, a, v_pred = np.empty((3, nodes)), np.empty((3, nodes)), np.empty((3, nodes))
    half = 0.5 * h
    reeled = 0
    if record:
        _record(rigid, 0, p, v, nodes, dim)
    _accelerations(p, v, nodes, dim, tension, inv_mass, hill, c, work, a)
    for step in range(steps):
        n = nodes - reeled
        for k in range(3):
            for i in range(n):
                kick = half * a[k, i]
                v_half = v[k, i] + kick
                p[k, i] = p[k, i] + h * v_half
                v[k, i] = v_half
                v_pred[k, i] = v_half + kick
        _accelerations(p, v_pred, n, dim, tension, inv_mass[reeled:], hill, c, work, a)
        for k in range(3):
            for i in range(n):
                v[k, i] = v[k, i] + half * a[k, i]
        if record:
            _record(rigid, step + 1, p, v, n, dim)
        if _capture(p, v, n, dim, c[P_CAPTURE2]):
            reeled += 1
            _accelerations(p, v, n - 1, dim, tension, inv_mass[reeled:], hill, c, work, a)
    return reeled


@njit(**_JIT)
def integrate(p_packed, v_packed, masses, dim, tension, h, steps, rk4, hill, record, c):
    """``steps`` steps of velocity Verlet (or RK4) at reel tension ``tension`` >= 0.

    Parameters
    ----------
    p_packed, v_packed : ndarray of complex128
        Packed node positions and velocities (see :meth:`FlexibleTether.pack`).
    masses : ndarray, shape (n_beads,)
        Deployed bead masses.
    dim : int
        2 (in-plane) or 3.
    tension, h : float
        Reel tension and step.
    steps : int
    rk4, hill, record : bool
        RK4 instead of Verlet; linearised Hill gravity; record the subsatellite's state at the
        integrator's quadrature nodes.
    c : ndarray
        Constants from :func:`pack_parameters`.

    Returns
    -------
    p_packed, v_packed : ndarray of complex128
        The end state (shorter by the beads reeled in).
    reeled : int
        Beads reeled in (the first ``reeled`` of ``masses``).
    rigid : ndarray, shape (4, samples)
        The subsatellite's rigid-equivalent state (theta, theta', Lambda, Lambda') at each
        quadrature node of the integrator (no columns unless ``record``).
    """
    nodes = masses.shape[0] + 1
    p, v = np.zeros((3, nodes)), np.zeros((3, nodes))
    _unpack(p_packed, nodes, dim, p)
    _unpack(v_packed, nodes, dim, v)
    inv_mass = 1.0 / masses
    rigid = np.zeros((4, (4 * steps if rk4 else steps + 1) if record else 0))
    if rk4:
        reeled = _rk4(p, v, nodes, dim, tension, h, steps, inv_mass, hill, rigid, c)
    else:
        reeled = _verlet(p, v, nodes, dim, tension, h, steps, inv_mass, hill, rigid, c)
    n = nodes - reeled
    return _pack(p, n, dim), _pack(v, n, dim), reeled, rigid
