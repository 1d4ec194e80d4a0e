"""JSBSim's own f15 as the truth plant of the F-15 fault environment (model-mismatch tests).

:class:`JSBSimF15FaultEnv` is :class:`~tether_env.envs.f15_fault.F15FaultEnv` with the aircraft
flown by JSBSim (``aircraft/f15``, the model our tables are read from) instead of
:class:`~tether_env.physics.f15.F15Plant`. Everything else is the environment's own: the
initial-state draw, the sensor suite and its noise streams (so a seed draws the same noise as on
our plant), the fault schedule, reward and termination; ``env.plant`` and ``env.trim`` stay our
model, the one a filter or controller is designed on. :class:`JSBSimF15` is the truth itself,
and :func:`load_f15`, :func:`trim_level` set JSBSim up (shared with the tests).

JSBSim set-up. One frame is 0.01 s, the environment's physics step (two frames per 0.02 s
control period, the command held). The four integrators are switched from JSBSim's default
rectangular Euler (which at 120 Hz removes ~12 % of the Dutch-roll damping) to Adams-Bashforth 3,
so the mismatch is the models', not the integrators'. What differs from our plant is JSBSim's
and stays in the truth: a rotating WGS84 Earth (at latitude 0, the apparent gravity at 20,000 ft
is 32.03 ft/s² against our constant 32.17), fuel burn, FGTurbine's spool dynamics, actuators that
are pure rate limits (ours add a 0.05 s lag), the FCS's small yaw damper, |δe| of the symmetric
stabilator, and the physical-sign CLq of our model (JSBSim's file has the opposite sign). A
prior model with JSBSim's Earth and CLq sign is ``F15Plant(F15Params.jsbsim_faithful())``
(:class:`~tether_env.physics.f15.F15Params`; docs/f15.md measures what each term changes).

State mapping (JSBSim works in ft, ft/s and rad like our plant; its body axes are ours: x
forward, y right, z down; the conventions are checked against our trim in the tests):

=========================  ==========================================================
our state                  JSBSim
=========================  ==========================================================
north, east (ft)           from latitude and longitude 0 (where JSBSimF15 starts):
                           position/lat-gc-rad, long-gc-rad times the aircraft's
                           radius (the arc at its altitude, as our flat Earth integrates)
altitude (ft)              position/h-sl-ft
u, v, w (ft/s)             velocities/u-fps, v-fps, w-fps (relative to the Earth)
quaternion                 of the 3-2-1 Euler angles attitude/phi-rad, theta-rad, psi-rad
                           (body to local NED, as :func:`quaternion_from_euler`; psi is
                           wrapped from [0, 2π) to (-π, π])
p, q, r (rad/s)            velocities/p-rad_sec, q-rad_sec, r-rad_sec
engine power levels        FGTurbine's N2norm = (n2 - idle N2) / (max N2 - idle N2)
surfaces (rad)             see the faults below
=========================  ==========================================================

The measurement truth (:data:`~tether_env.physics.f15.MEASUREMENT_NAMES`) is JSBSim's own:
velocities/vt-fps, aero/alpha-rad, aero/beta-rad, the rates, the Euler angles, the altitude and
the specific force, the total non-gravitational body force forces/fb[xyz]-total-lbs over
inertia/mass-slugs. The environment's sensor models then measure it.

Faults. JSBSim's f15 has one symmetric stabilator (``fcs/elevator-pos-rad``) and one aileron
channel, not two independent stabilator halves, and its FCS rewrites every ``fcs/*-pos-*``
property each frame from its actuators (the kinematic components keep their own state: a
position written from outside is overwritten in the same frame). A fault is therefore realised on
the commands entering JSBSim's actuators; these are pure rate limits, so each position settles on
its faulted command after a rate-limited transit. Every control period, with the effective
deflections δ_i = clip(k_i c_i + b_i) of our plant (c the physical command, k, b the fault
parameters; a locked or hard-over half is k = 0, b = its position):

- the elevator is commanded to the symmetric part (δ_L + δ_R) / 2. In our plant each half
  carries half of CLδe, Cmδe and CDδe, so the longitudinal forces and moments depend on exactly
  this mean, which is JSBSim's ``fcs/elevator-pos-rad``;
- the differential part d = δ_L - δ_R, which in our plant only rolls the aircraft (the halves'
  lift at ± ``stabilator_arm_ft``), is added to the aileron command as the equivalent roll input
  K d, K = (∂ṗ/∂δ_L - ∂ṗ/∂δ_R) / (2 ∂ṗ/∂δ_a) of our plant at the trim (1.48 at 20,000 ft and
  780 ft/s): the same roll acceleration. The aileron's side force and yaw come with it
  (∂ṙ = +0.105 d against our differential's -0.068 d, both ~200x smaller than the roll
  ∂ṗ = 20 d rad/s²): a mismatch of the realisation we leave in;
- rudder and throttle are commanded as they are (the throttle to both engines).

A lock "where it is" takes the left half's position at the onset, x[15], which before any fault is
JSBSim's elevator position. JSBSim has no separate halves to report, so the truth's surface states
are the split the fault defines: x[15], x[16] = elevator position ± d/2 and x[17] = aileron
position - K d, with d the commanded differential. Wing damage has no JSBSim counterpart and
raises.
"""

import numpy as np

from tether_env.envs.f15_fault import PHYSICS_DT, F15FaultEnv, command_to_action
from tether_env.physics.f15 import F15Plant, euler_from_quaternion, quaternion_from_euler

__all__ = [
    "ADAMS_BASHFORTH_3",
    "INTEGRATORS",
    "JSBSimF15",
    "JSBSimF15FaultEnv",
    "load_f15",
    "measurement_truth",
    "plant_state",
    "trim_level",
]

ADAMS_BASHFORTH_3 = 4  # JSBSim's integrator code
INTEGRATORS = (
    "simulation/integrator/rate/rotational",
    "simulation/integrator/rate/translational",
    "simulation/integrator/position/rotational",
    "simulation/integrator/position/translational",
)


def load_f15(dt: float | None = None, integrator: int | None = ADAMS_BASHFORTH_3):
    """A fresh, quiet ``jsbsim.FGFDMExec`` with the f15 loaded.

    Parameters
    ----------
    dt : float, optional
        Frame (s); JSBSim's default (1/120 s) when None. Set before loading: the FCS components
        take their time step at load time.
    integrator : int or None
        Code of the integrator of all four integrations (:data:`INTEGRATORS`); None keeps
        JSBSim's default (rectangular Euler for the rates).
    """
    import jsbsim

    # The global level, before the constructor: it prints a banner on stdout otherwise (the
    # estimation script may write JSON there).
    jsbsim.FGJSBBase().debug_lvl = 0
    fdm = jsbsim.FGFDMExec(None)
    fdm.set_debug_level(0)
    if dt is not None:
        fdm.set_dt(dt)
    fdm.load_model("f15")
    if integrator is not None:
        for name in INTEGRATORS:
            fdm[name] = integrator
    return fdm


def trim_level(fdm, altitude_ft: float, *, airspeed_fps=None, calibrated_airspeed_kt=None):
    """JSBSim's own trim (``simulation/do_simple_trim``) of level flight, engines running.

    Give the true airspeed (ft/s) or the calibrated airspeed (kt). Returns ``fdm``.
    """
    fdm["ic/h-sl-ft"] = altitude_ft
    if calibrated_airspeed_kt is not None:
        fdm["ic/vc-kts"] = calibrated_airspeed_kt
    else:
        fdm["ic/vt-fps"] = airspeed_fps
    fdm["ic/gamma-deg"] = 0.0
    fdm.run_ic()
    fdm["propulsion/set-running"] = -1
    fdm["simulation/do_simple_trim"] = 1
    return fdm


def _power(fdm, engine: int, data) -> float:
    n2 = fdm[f"propulsion/engine[{engine}]/n2"]
    return (n2 - data.idle_n2) / (data.max_n2 - data.idle_n2)


def plant_state(fdm, plant: F15Plant, differential=0.0, equivalent_aileron=0.0) -> np.ndarray:
    """JSBSim's state in the layout of :data:`~tether_env.physics.f15.STATE_NAMES` (19,).

    ``differential`` is the commanded stabilator differential δ_L - δ_R and
    ``equivalent_aileron`` its gain K into the aileron (see the module docstring); ``plant``
    gives the engines' N2 range.
    """
    yaw = np.angle(np.exp(1j * fdm["attitude/psi-rad"]))
    quat = quaternion_from_euler(fdm["attitude/phi-rad"], fdm["attitude/theta-rad"], yaw)
    elevator = fdm["fcs/elevator-pos-rad"]
    latitude = fdm["position/lat-gc-rad"]
    radius = fdm["position/radius-to-vehicle-ft"]
    engine = plant.data.engine
    return np.array(
        [
            radius * latitude,
            radius * np.cos(latitude) * fdm["position/long-gc-rad"],
            fdm["position/h-sl-ft"],
            fdm["velocities/u-fps"], fdm["velocities/v-fps"], fdm["velocities/w-fps"],
            *quat,
            fdm["velocities/p-rad_sec"], fdm["velocities/q-rad_sec"], fdm["velocities/r-rad_sec"],
            _power(fdm, 0, engine), _power(fdm, 1, engine),
            elevator + 0.5 * differential,
            elevator - 0.5 * differential,
            fdm["fcs/left-aileron-pos-rad"] - equivalent_aileron * differential,
            fdm["fcs/rudder-pos-rad"],
        ]
    )  # fmt: skip


def measurement_truth(fdm) -> np.ndarray:
    """JSBSim's values of :data:`~tether_env.physics.f15.MEASUREMENT_NAMES` (13,)."""
    mass = fdm["inertia/mass-slugs"]
    return np.array(
        [
            fdm["velocities/vt-fps"], fdm["aero/alpha-rad"], fdm["aero/beta-rad"],
            fdm["velocities/p-rad_sec"], fdm["velocities/q-rad_sec"], fdm["velocities/r-rad_sec"],
            fdm["attitude/phi-rad"], fdm["attitude/theta-rad"],
            np.angle(np.exp(1j * fdm["attitude/psi-rad"])),
            fdm["position/h-sl-ft"],
            *(fdm[f"forces/fb{axis}-total-lbs"] / mass for axis in "xyz"),
        ]
    )  # fmt: skip


def _roll_acceleration_per_deflection(plant: F15Plant, trim) -> np.ndarray:
    """d(roll acceleration)/d(deflection) of the left and right stabilator and the aileron at
    trim (complex step: exact to rounding, the model being analytic there)."""
    step = 1e-30
    surfaces = [15, 16, 17]  # state indices of the left, right stabilator and aileron positions
    x = np.tile(trim.x.astype(complex), (len(surfaces), 1))
    x[np.arange(len(surfaces)), surfaces] += 1j * step
    u = np.tile(trim.u, (len(surfaces), 1))
    return plant.f(x, u).imag[:, 10] / step


class JSBSimF15:
    """JSBSim's f15 flown as a truth plant in :class:`F15Plant`'s layout, faults included.

    Parameters
    ----------
    plant : F15Plant
        Our model: surface travel (JSBSim's, read from the same file), the engines' N2 range,
        and the linearisation that gives the equivalent aileron K.
    trim : TrimResult
        Where K is taken.
    dt : float
        JSBSim frame (s).
    integrator : int or None
        See :func:`load_f15`.

    Attributes
    ----------
    fdm : jsbsim.FGFDMExec or None
        The aircraft of the current episode (a fresh one per :meth:`reset`).
    equivalent_aileron : float
        K: aileron (rad) per rad of stabilator differential, equal in roll acceleration.
    """

    def __init__(self, plant: F15Plant, trim, dt: float = PHYSICS_DT, integrator=ADAMS_BASHFORTH_3):
        self.plant, self.dt, self.integrator = plant, float(dt), integrator
        left, right, aileron = _roll_acceleration_per_deflection(plant, trim)
        self.equivalent_aileron = float((left - right) / (2.0 * aileron))
        self.fdm = None
        self._differential = 0.0

    def _command(self, deflections, throttle):
        """Set JSBSim's actuator commands for effective deflections (left, right, aileron,
        rudder; rad) and the two engines' throttles."""
        left, right, aileron, rudder = deflections
        self._differential = left - right
        mean = 0.5 * (left + right)
        aileron = aileron + self.equivalent_aileron * self._differential
        # JSBSim's normalised commands map each side of zero onto the travel, as the
        # environment's actions do (JSBSim clips them to +-1).
        norm = command_to_action(np.array([mean, mean, aileron, rudder, 0.0]), self.plant)
        fdm = self.fdm
        fdm["fcs/elevator-cmd-norm"], fdm["fcs/aileron-cmd-norm"], fdm["fcs/rudder-cmd-norm"] = (
            norm[:3]
        )
        fdm["fcs/throttle-cmd-norm[0]"], fdm["fcs/throttle-cmd-norm[1]"] = throttle

    def _truth(self):
        x = plant_state(self.fdm, self.plant, self._differential, self.equivalent_aileron)
        return x, measurement_truth(self.fdm)

    def reset(self, x):
        """Start a fresh JSBSim at our state x (19,): attitude, velocity, rates, altitude,
        surfaces on their deflections, engines in steady state at their power levels.

        Returns the truth state (19,) and measurement truth (13,), which reproduce x.
        """
        self.fdm = fdm = load_f15(self.dt, self.integrator)
        roll, pitch, yaw = (float(a[0]) for a in euler_from_quaternion(x[6:10]))
        # Attitude before the body velocity, so that JSBSim takes u, v, w in the final body axes.
        initial = {
            "ic/lat-gc-rad": 0.0, "ic/long-gc-rad": 0.0, "ic/h-sl-ft": x[2],
            "ic/phi-rad": roll, "ic/theta-rad": pitch, "ic/psi-true-rad": yaw,
            "ic/u-fps": x[3], "ic/v-fps": x[4], "ic/w-fps": x[5],
            "ic/p-rad_sec": x[10], "ic/q-rad_sec": x[11], "ic/r-rad_sec": x[12],
        }  # fmt: skip
        for name, value in initial.items():
            fdm[name] = float(value)
        self._command(x[15:19], np.clip(x[13:15], 0.0, 1.0))
        # In trim mode the actuators jump to their commands; the engines run (N2 = 100 %)
        # and are then settled at the throttles, which run_ic has passed to the engines.
        fdm.set_trim_status(True)
        fdm["propulsion/set-running"] = -1
        fdm.run_ic()
        fdm.get_propulsion().get_steady_state()
        fdm.set_trim_status(False)
        return self._truth()

    def advance(self, u, p, duration: float):
        """Fly ``duration`` s with the physical control u (5,) held and the fault parameters
        p (10,) of :data:`~tether_env.physics.f15.PARAMETER_NAMES`; returns (x, y) as
        :meth:`reset`."""
        u, p = np.asarray(u, dtype=float), np.asarray(p, dtype=float)
        if np.any(p[8:10] != 0.0):
            raise ValueError("JSBSim's f15 has no wing-damage model")
        deflections = np.clip(
            p[0:4] * u[0:4] + p[4:8], self.plant.surface_min, self.plant.surface_max
        )
        self._command(deflections, np.full(2, np.clip(u[4], 0.0, 1.0)))
        for _ in range(round(duration / self.dt)):
            self.fdm.run()
        return self._truth()


class JSBSimF15FaultEnv(F15FaultEnv):
    """:class:`~tether_env.envs.f15_fault.F15FaultEnv` with JSBSim's f15 as the truth plant.

    Takes the arguments of ``F15FaultEnv`` (``plant`` is the model the environment's trim,
    action mapping and ``env.plant`` use; the truth is JSBSim) and ``integrator`` (see
    :func:`load_f15`). Every reset starts a fresh JSBSim at the drawn initial state; ``info``
    reports JSBSim's state in our layout (see the module docstring). Needs the ``jsbsim``
    package (extra ``jsbsim``).
    """

    def __init__(self, *args, integrator=ADAMS_BASHFORTH_3, **kwargs):
        super().__init__(*args, **kwargs)
        self.truth = JSBSimF15(self.plant, self.trim, PHYSICS_DT, integrator)

    def _start(self, x):
        return self.truth.reset(x)

    def _advance(self, u, p):
        return self.truth.advance(u, p, self.dt)
