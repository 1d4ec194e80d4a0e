"""JSBSim's public F-15 model read at load time into arrays for vectorised evaluation.

Nothing of the aircraft is pasted into this source: :func:`load_f15_data` parses
``aircraft/f15/f15.xml`` and its engine file from the installed ``jsbsim`` package (or from a
directory given explicitly) and returns an :class:`F15Data`.

The aerodynamic coefficients are JSBSim ``<function>`` products of properties, an optional
table in angle of attack (and Mach) and a constant. Every table is resampled, exactly, onto the
union of all breakpoints (a piecewise-(bi)linear function stays (bi)linear on a refined grid, and
JSBSim clamps outside a table just as the resampling does), so one bilinear lookup evaluates all
of them at once. Each coefficient's remaining factors are recorded as indices into a fixed list
of flight variables (:data:`AERO_VARIABLES`).
"""

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

__all__ = [
    "AERO_AXES",
    "AERO_VARIABLES",
    "AeroTables",
    "EngineData",
    "F15Data",
    "MassProperties",
    "SurfaceLimits",
    "jsbsim_root",
    "load_f15_data",
]

AERO_AXES = ("DRAG", "SIDE", "LIFT", "ROLL", "PITCH", "YAW")
# Flight variables a coefficient may multiply; "one" pads products of fewer factors.
AERO_VARIABLES = (
    "one",
    "aero/alpha-rad",
    "aero/beta-rad",
    "aero/mag-beta-rad",
    "velocities/mach",
    "fcs/elevator-pos-rad",
    "fcs/mag-elevator-pos-rad",
    "fcs/left-aileron-pos-rad",
    "fcs/rudder-pos-rad",
    "aero/ci2vel",
    "aero/bi2vel",
    "velocities/p-aero-rad_sec",
    "velocities/q-aero-rad_sec",
    "velocities/r-aero-rad_sec",
)
_ALPHADOT = "aero/alphadot-rad_sec"
_DYNAMIC_PRESSURE = "aero/qbar-psf"
_AREA = "metrics/Sw-sqft"
_REFERENCE_LENGTHS = ("metrics/bw-ft", "metrics/cbarw-ft")
_TO_FT = {"FT": 1.0, "IN": 1.0 / 12.0, "M": 1.0 / 0.3048}
_TO_FT2 = {"FT2": 1.0, "M2": 1.0 / 0.3048**2}
_TO_LBS = {"LBS": 1.0, "KG": 1.0 / 0.45359237}
_TO_SLUG_FT2 = {"SLUG*FT2": 1.0, "KG*M2": 1.0 / 1.35581795}
_G0 = 32.174049


@dataclass(frozen=True)
class AeroTables:
    """All aerodynamic coefficients of the model, stacked for one batched evaluation.

    Attributes
    ----------
    names : tuple of str
        JSBSim coefficient names, e.g. ``"aero/coefficient/CLalpha"``.
    axis : ndarray of int, shape (n,)
        Index into :data:`AERO_AXES`.
    value : ndarray, shape (n,)
        Constant factor (1 where the XML has none).
    table : ndarray, shape (n, n_alpha, n_mach)
        Table value on the union grid (1 where the coefficient has no table).
    alpha_grid, mach_grid : ndarray
        Union breakpoints, rad and Mach.
    variables : ndarray of int, shape (n, n_factors)
        Indices into :data:`AERO_VARIABLES` (plus ground-effect functions, numbered after them)
        of the factors besides dynamic pressure, area and reference length.
    reference_length : ndarray, shape (n,)
        1 for forces, span or chord (ft) for moments.
    alphadot : ndarray of bool, shape (n,)
        Coefficients proportional to the angle-of-attack rate (the factor itself is left out of
        ``variables``; the plant solves for it).
    functions : tuple of (str, str, ndarray, ndarray)
        Named helper functions (ground effect): name, input property, breakpoints, values.
    """

    names: tuple
    axis: np.ndarray
    value: np.ndarray
    table: np.ndarray
    alpha_grid: np.ndarray
    mach_grid: np.ndarray
    variables: np.ndarray
    reference_length: np.ndarray
    alphadot: np.ndarray
    functions: tuple

    def index(self, name: str) -> int:
        """Position of a coefficient by its JSBSim name."""
        return self.names.index(name)


@dataclass(frozen=True)
class MassProperties:
    """Mass, centre of gravity and inertia tensor about the centre of gravity.

    ``inertia`` is the body-axis tensor (x forward, y right, z down) in slug ft², products
    included with their tensor sign, computed the way JSBSim does: the base inertia of the XML
    plus the parallel-axis terms of the empty mass, point masses and fuel tanks about the loaded
    centre of gravity.
    """

    mass: float
    cg_structural_ft: np.ndarray
    inertia: np.ndarray


@dataclass(frozen=True)
class EngineData:
    """Turbine thrust tables (JSBSim FGTurbine without afterburner).

    Thrust = ``mil_thrust`` * (idle + (1 - idle) * mil * n2norm²) with ``idle`` and ``mil`` the
    tables in (Mach, density altitude ft), as FGTurbine computes it; n2norm = (N2 - ``idle_n2``)
    / (``max_n2`` - ``idle_n2``) is the engine power level (N2 in percent).
    """

    mil_thrust_lbf: float
    mach: np.ndarray
    altitude_ft: np.ndarray
    idle: np.ndarray
    mil: np.ndarray
    locations_structural_ft: np.ndarray
    idle_n2: float
    max_n2: float


@dataclass(frozen=True)
class SurfaceLimits:
    """Position limits (rad) and the average full-travel rate (rad/s) of one control channel."""

    minimum: float
    maximum: float
    rate: float


@dataclass(frozen=True)
class F15Data:
    """Everything the plant needs from the JSBSim F-15 files (US customary units)."""

    wing_area: float
    span: float
    chord: float
    aero_reference_structural_ft: np.ndarray
    mass: MassProperties
    engine: EngineData
    stabilator: SurfaceLimits
    aileron: SurfaceLimits
    rudder: SurfaceLimits
    aero: AeroTables
    source: str


def jsbsim_root() -> Path:
    """Data directory of the installed ``jsbsim`` package."""
    import jsbsim

    return Path(jsbsim.get_default_root_dir())


def _number(element, tag, units=None):
    child = element.find(tag)
    if child is None:
        raise ValueError(f"missing <{tag}> in <{element.tag}>")
    value = float(child.text)
    if units is not None:
        value *= units[child.get("unit", next(iter(units)))]
    return value


def _point(element):
    """A <location> in ft (structural frame: x aft, y right, z up)."""
    scale = _TO_FT[element.get("unit", "IN")]
    return np.array([float(element.find(axis).text) for axis in ("x", "y", "z")]) * scale


def _structural_to_body(vector):
    return np.array([-vector[0], vector[1], -vector[2]])


def _parse_table(table):
    """Breakpoints and values of a JSBSim <table>: (vars, row_keys, col_keys or None, data)."""
    variables = [v.text.strip() for v in table.findall("independentVar")]
    rows = [line.split() for line in table.find("tableData").text.strip().splitlines()]
    rows = [[float(x) for x in row] for row in rows if row]
    if len(variables) == 1:
        data = np.array(rows)
        return variables, data[:, 0], None, data[:, 1]
    if len(variables) == 2:
        columns = np.array(rows[0])
        body = np.array(rows[1:])
        return variables, body[:, 0], columns, body[:, 1:]
    raise ValueError(f"tables of {len(variables)} variables are not supported")


def _mass_properties(root):
    balance = root.find("mass_balance")
    base = np.array(
        [
            [_number(balance, "ixx", _TO_SLUG_FT2), 0.0, 0.0],
            [0.0, _number(balance, "iyy", _TO_SLUG_FT2), 0.0],
            [0.0, 0.0, _number(balance, "izz", _TO_SLUG_FT2)],
        ]
    )
    products = {"ixy": (0, 1), "ixz": (0, 2), "iyz": (1, 2)}
    # negated_crossproduct_inertia (JSBSim's default) means the XML gives the tensor element
    # itself, i.e. minus the product integral.
    negated = balance.get("negated_crossproduct_inertia", "true") == "true"
    for tag, (i, j) in products.items():
        if balance.find(tag) is not None:
            element = _number(balance, tag, _TO_SLUG_FT2)
            base[i, j] = base[j, i] = element if negated else -element
    masses = [(_number(balance, "emptywt", _TO_LBS), _point(balance.find("location[@name='CG']")))]
    for pointmass in balance.findall("pointmass"):
        masses.append((_number(pointmass, "weight", _TO_LBS), _point(pointmass.find("location"))))
    for tank in root.find("propulsion").findall("tank"):
        masses.append((_number(tank, "contents", _TO_LBS), _point(tank.find("location"))))
    weights = np.array([w for w, _ in masses])
    points = np.array([p for _, p in masses])
    cg = weights @ points / weights.sum()
    inertia = base.copy()
    for weight, point in masses:
        r = _structural_to_body(point - cg)
        inertia += weight / _G0 * (r @ r * np.eye(3) - np.outer(r, r))
    return MassProperties(mass=weights.sum() / _G0, cg_structural_ft=cg, inertia=inertia)


def _engine(root, directory):
    engines = root.find("propulsion").findall("engine")
    files = {e.get("file") for e in engines}
    if len(files) != 1:
        raise ValueError(f"expected identical engines, got {files}")
    engine_root = ET.parse(directory / "engine" / f"{files.pop()}.xml").getroot()
    tables = {}
    for function in engine_root.findall("function"):
        variables, rows, columns, data = _parse_table(function.find("table"))
        if variables != ["velocities/mach", "atmosphere/density-altitude"]:
            raise ValueError(f"unexpected engine table variables {variables}")
        tables[function.get("name")] = (rows, columns, data)
    idle, mil = tables["IdleThrust"], tables["MilThrust"]
    mach = np.union1d(idle[0], mil[0])
    altitude = np.union1d(idle[1], mil[1])
    return EngineData(
        mil_thrust_lbf=_number(engine_root, "milthrust"),
        mach=mach,
        altitude_ft=altitude,
        idle=_resample_2d(*idle, mach, altitude),
        mil=_resample_2d(*mil, mach, altitude),
        locations_structural_ft=np.array([_point(e.find("thruster/location")) for e in engines]),
        idle_n2=_number(engine_root, "idlen2"),
        max_n2=_number(engine_root, "maxn2"),
    )


def _resample_2d(rows, columns, data, new_rows, new_columns):
    """Exact resampling of a clamped bilinear table onto a refined grid."""
    along_rows = np.array([np.interp(new_rows, rows, data[:, j]) for j in range(data.shape[1])])
    return np.array(
        [np.interp(new_columns, columns, along_rows[:, i]) for i in range(len(new_rows))]
    )


def _surface(channel):
    """Limits and average rate of the first kinematic + aerosurface_scale pair of a channel."""
    kinematic = channel.find("kinematic")
    settings = kinematic.findall("traverse/setting")
    positions = [float(s.find("position").text) for s in settings]
    travel_time = sum(float(s.find("time").text) for s in settings[1:])
    scale = channel.find("aerosurface_scale")
    gain = float(scale.find("gain").text)
    low, high = (float(scale.find(f"range/{b}").text) * abs(gain) for b in ("min", "max"))
    if positions[0] != -1 or positions[-1] != 1:
        raise ValueError("expected a traverse from -1 to 1")
    return SurfaceLimits(minimum=low, maximum=high, rate=(high - low) / travel_time)


def _aero_tables(aerodynamics, clq_sign):
    functions = []
    for function in aerodynamics.findall("function"):
        variables, xp, _, fp = _parse_table(function.find("table"))
        functions.append((function.get("name"), variables[0], xp, fp))
    variable_names = list(AERO_VARIABLES) + [f[0] for f in functions]

    entries = []
    for axis in aerodynamics.findall("axis"):
        for function in axis.findall("function"):
            product = function.find("product")
            properties = [p.text.strip() for p in product.findall("property")]
            values = [float(v.text) for v in product.findall("value")]
            table = product.find("table")
            entries.append(
                (
                    function.get("name"),
                    axis.get("name"),
                    properties,
                    np.prod(values),
                    None if table is None else _parse_table(table),
                )
            )

    alpha_grid, mach_grid = np.array([0.0]), np.array([0.0])
    for *_, table in entries:
        if table is not None:
            variables, rows, columns, _ = table
            if variables[0] != "aero/alpha-rad":
                raise ValueError(f"unsupported table variable {variables[0]}")
            alpha_grid = np.union1d(alpha_grid, rows)
            if columns is not None:
                if variables[1] != "velocities/mach":
                    raise ValueError(f"unsupported table variable {variables[1]}")
                mach_grid = np.union1d(mach_grid, columns)

    n_factors = max(len(props) for _, _, props, _, _ in entries)
    names, axes, values, tables, factors, lengths, alphadot = [], [], [], [], [], [], []
    for name, axis, properties, value, table in entries:
        if _DYNAMIC_PRESSURE not in properties or _AREA not in properties:
            raise ValueError(f"{name}: expected qbar * area in the product")
        rest = [p for p in properties if p not in (_DYNAMIC_PRESSURE, _AREA)]
        length = 1.0
        for reference in _REFERENCE_LENGTHS:
            if reference in rest:
                rest.remove(reference)
                length = reference
        alphadot.append(_ALPHADOT in rest)
        rest = [p for p in rest if p != _ALPHADOT]
        unknown = set(rest) - set(variable_names)
        if unknown:
            raise ValueError(f"{name}: unsupported properties {sorted(unknown)}")
        if name.endswith("/CLq") and clq_sign == "physical":
            value = abs(value)
        names.append(name)
        axes.append(AERO_AXES.index(axis))
        values.append(value)
        factors.append([variable_names.index(p) for p in rest] + [0] * (n_factors - len(rest)))
        lengths.append(length)
        if table is None:
            tables.append(np.ones((len(alpha_grid), len(mach_grid))))
        elif table[2] is None:
            column = np.interp(alpha_grid, table[1], table[3])
            tables.append(np.repeat(column[:, None], len(mach_grid), axis=1))
        else:
            tables.append(_resample_2d(table[1], table[2], table[3], alpha_grid, mach_grid))
    return names, axes, values, tables, factors, lengths, alphadot, alpha_grid, mach_grid, functions


def load_f15_data(
    root_dir: str | Path | None = None, clq_sign: Literal["physical", "jsbsim"] = "physical"
) -> F15Data:
    """Parse the JSBSim F-15 model.

    Parameters
    ----------
    root_dir : path, optional
        JSBSim data directory holding ``aircraft/f15/f15.xml`` and ``engine/``; default the
        installed package's (:func:`jsbsim_root`).
    clq_sign : {"physical", "jsbsim"}
        JSBSim's lift-due-to-pitch-rate coefficient CLq is -17.2: a nose-up pitch rate raises
        the stabilator's local incidence, so it must add lift, not remove it. "physical" (the
        default) uses +|CLq|; "jsbsim" keeps the file's sign, to replicate JSBSim exactly.
    """
    if clq_sign not in ("physical", "jsbsim"):
        raise ValueError(f"clq_sign must be 'physical' or 'jsbsim', got {clq_sign!r}")
    directory = Path(root_dir) if root_dir is not None else jsbsim_root()
    path = directory / "aircraft" / "f15" / "f15.xml"
    root = ET.parse(path).getroot()
    metrics = root.find("metrics")
    spans = {tag: _number(metrics, tag, _TO_FT) for tag in ("wingspan", "chord")}
    (names, axes, values, tables, factors, lengths, alphadot, alpha_grid, mach_grid, functions) = (
        _aero_tables(root.find("aerodynamics"), clq_sign)
    )
    reference = {"metrics/bw-ft": spans["wingspan"], "metrics/cbarw-ft": spans["chord"], 1.0: 1.0}
    channels = {c.get("name"): c for c in root.find("flight_control").findall("channel")}
    return F15Data(
        wing_area=_number(metrics, "wingarea", _TO_FT2),
        span=spans["wingspan"],
        chord=spans["chord"],
        aero_reference_structural_ft=_point(metrics.find("location[@name='AERORP']")),
        mass=_mass_properties(root),
        engine=_engine(root, directory),
        stabilator=_surface(channels["Pitch"]),
        aileron=_surface(channels["Roll"]),
        rudder=_surface(channels["Yaw"]),
        aero=AeroTables(
            names=tuple(names),
            axis=np.array(axes),
            value=np.array(values),
            table=np.array(tables),
            alpha_grid=alpha_grid,
            mach_grid=mach_grid,
            variables=np.array(factors),
            reference_length=np.array([reference[length] for length in lengths]),
            alphadot=np.array(alphadot),
            functions=tuple(functions),
        ),
        source=str(path),
    )
