"""Controllers that hold the F-15 through a stabilator fault, all as SB3-style policies.

All three act on the same 20-component input, laid out like the estimate of
:class:`controllers.f15_estimation.F15EstimationModel`: 16 flight states in Euler coordinates and
the gain k and offset b of both stabilator halves. Fed by a filter
(:class:`controllers.in_the_loop.FilterInTheLoop`) that input is the estimate; fed by
:class:`PrivilegedObservation` it is the true state and the true fault (the oracle).

Prior model: :class:`LinearF15Model`, the aircraft linearised at trim in a reduced state of 11
deviations (altitude, u, v, w, roll, pitch, p, q, r and the two engines' power: the filter state
without heading, which nothing depends on on a flat Earth, and without the actuator states) and
4 controls (symmetric stabilator, aileron, rudder, throttle: the environment's action). The
actuators (0.05 s lag) are taken as quasi-static, the effective deflection k u + b: their
-20 /s modes are not resolved by a low-degree polynomial over the horizon (the solver rejects
such plans as unresolved), and they are fast beside the 2-4 rad/s short period. The fault
parameters enter exactly through the effective deflection: they scale the stabilator column of
B and add a constant term. The nonlinear model (16 Euler-coordinate states, numerical Jacobians
and Lagrangian Hessians) took 0.45 s for one Newton iteration at N = 10 (measured on the shared
2-core machine), twenty times the 20 ms control period.

- :func:`srukf_factory`: fresh square-root UKFs of the environment's sensors, for
  :class:`~controllers.in_the_loop.FilterInTheLoop`.
- :class:`TrimLQRPolicy`: the fault-unaware baseline, the infinite-horizon LQR of the nominal
  model.
- :class:`FaultAdaptiveRHC`: receding-horizon control with the pseudospectral solver (Newton) on
  the model *with the current fault estimate*: at each decision it re-trims the model for the
  estimate (the steady state that best holds the commanded attitude and altitude with the
  stabilator as it is, every control inside its travel, sideslip discouraged), and uses the
  Riccati solution of the estimated model as terminal weight.
  Without constraints on the linear model, the plan's first control is the LQR of the
  estimated model about the re-trimmed point: the receding horizon's contribution is that the
  plan changes the moment the estimate does.
"""

from collections.abc import Callable

import gymnasium as gym
import numpy as np
import scipy.linalg

from controllers.f15_estimation import (
    N_FILTER_STATE,
    PARAMETER_INDEX,
    F15EstimationModel,
    to_filter_state,
    to_plant_state,
)
from controllers.filters.base import KalmanFilterBase
from controllers.numdiff import jacobian
from controllers.pseudospectral import OptimalControlProblem
from controllers.rhc import RecedingHorizonPolicy
from tether_env.envs.f15_fault import (
    ACTION_WEIGHT,
    TRACKING_ERROR_SCALE,
    TRACKING_ERROR_WEIGHT,
    action_to_command,
    command_to_action,
)
from tether_env.physics.f15 import SURFACE_NAMES, F15Plant

__all__ = [
    "FaultAdaptiveRHC",
    "LinearF15Model",
    "PrivilegedObservation",
    "TrimLQRPolicy",
    "euler_state_derivative",
    "srukf_factory",
]

# Filter-state indices kept in the reduced model (no heading, no actuator states).
REDUCED = np.array([0, 1, 2, 3, 4, 5, 7, 8, 9, 10, 11])
N_REDUCED = REDUCED.size
_SURFACES = slice(12, 16)  # filter-state indices of the effective deflections
# Plant control (5) from the environment's 4 controls: the stabilator drives both halves.
_CONTROL_MAP = np.array(
    [[1, 0, 0, 0], [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float
)


def euler_state_derivative(plant: F15Plant, xf, u, p=None):
    """Time derivative of filter states (K, 16) (Euler coordinates), complex-step safe."""
    xf = np.atleast_2d(xf)
    xdot = plant.f(to_plant_state(xf), u, p)
    roll, pitch = xf[:, 4], xf[:, 5]
    pp, qq, rr = xf[:, 7], xf[:, 8], xf[:, 9]
    turn = qq * np.sin(roll) + rr * np.cos(roll)
    euler_rates = [pp + turn * np.tan(pitch), qq * np.cos(roll) - rr * np.sin(roll),
                   turn / np.cos(pitch)]  # fmt: skip
    return np.column_stack([xdot[:, 2], xdot[:, 3:6], *euler_rates, xdot[:, 10:19]])


class LinearF15Model:
    """The F-15 linearised at trim, reduced to 11 states, with the stabilator fault exact.

    Parameters
    ----------
    plant : F15Plant
    trim : TrimResult

    Attributes
    ----------
    A, B : ndarray (11, 11), (11, 4)
        Nominal Jacobians in deviation coordinates (states from trim, controls from trim),
        the surfaces at their effective deflection.
    Q, R : ndarray
        Running weights equal to the environment's cost, linearised: Q = 2 Cᵀ W C on the
        tracked outputs (roll, pitch, altitude, airspeed, sideslip, p, q, r) plus 1e-6 on every
        state (detectability), R = 2 (w_a + extra) Dᵀ D (w_a = 0.01 of the environment per
        squared action, D the action per unit control): the environment's own weight gives
        gains (80° of stabilator per degree of pitch) that the quasi-static model cannot
        honour with real actuators, so ``action_weight`` adds to it.

    Parameters
    ----------
    plant : F15Plant
    trim : TrimResult
    action_weight : float
        The extra weight per squared action.
    """

    def __init__(self, plant: F15Plant, trim, action_weight: float = 30.0):
        self.plant, self.trim = plant, trim
        self.x_trim = to_filter_state(trim.x)[0]
        self.u_trim = trim.u.copy()
        self.control_trim = trim.u[[0, 2, 3, 4]]
        point = np.concatenate([self.x_trim, self.u_trim])[None]
        jac = jacobian(lambda z: euler_state_derivative(plant, z[:, :16], z[:, 16:]), point)[0]
        self.A = jac[np.ix_(REDUCED, REDUCED)]
        # d(flight state)/d(effective deflection) of each surface: left, right, aileron, rudder.
        self.surface_columns = jac[REDUCED, _SURFACES]
        self.B = self.surface_columns @ _CONTROL_MAP[:4] + jac[REDUCED][:, 16:] @ _CONTROL_MAP
        speed = np.linalg.norm(self.x_trim[1:4])
        outputs = np.zeros((8, N_REDUCED))
        outputs[0, 4] = outputs[1, 5] = outputs[2, 0] = 1.0
        outputs[3, 1:4] = self.x_trim[1:4] / speed
        outputs[4, 2] = 1.0 / speed
        outputs[5:8, 6:9] = np.eye(3)
        weight = np.diag(TRACKING_ERROR_WEIGHT / TRACKING_ERROR_SCALE**2)
        self.Q = 2.0 * outputs.T @ weight @ outputs + 1e-6 * np.eye(N_REDUCED)
        per_unit = 1.0 / np.abs(command_to_action(np.ones(5), plant) - command_to_action(
            np.zeros(5), plant))  # fmt: skip
        action_scale = np.diag(np.concatenate([per_unit[:3], [2.0]]))
        self.R = 2.0 * (ACTION_WEIGHT + action_weight) * action_scale.T @ action_scale
        self.lqr_gain = self.gain(self.A, self.B)[0]
        # Range of each control deviation (stabilator, aileron, rudder, throttle) from trim.
        lows = np.array([plant.surface_min[0], plant.surface_min[2], plant.surface_min[3], 0.0])
        highs = np.array([plant.surface_max[0], plant.surface_max[2], plant.surface_max[3], 1.0])
        self.control_low = lows - self.control_trim
        self.control_high = highs - self.control_trim

    def split(self, estimate):
        """Reduced deviation state (11,), stabilator gains k (2,) and offsets b (2,)."""
        estimate = np.asarray(estimate, dtype=float)
        deviation = estimate[:N_FILTER_STATE] - self.x_trim
        theta = estimate[N_FILTER_STATE:]
        return deviation[REDUCED], theta[:2], theta[2:]

    def faulty(self, gain, offset):
        """(B, c): control matrix and constant term of the model whose stabilator halves deflect
        by ``gain * u + offset`` from trim for a stabilator command u from trim (deviation
        coordinates; c = 0 for gain 1, offset 0)."""
        stabilators = self.surface_columns[:, :2]
        B = self.B.copy()
        B[:, 0] = stabilators @ np.asarray(gain, dtype=float)
        return B, stabilators @ np.asarray(offset, dtype=float)

    def effective_fault(self, k, b, command):
        """Gain and offset for :meth:`faulty` from estimated k, b and the stabilator command.

        Without excitation the data fix the deflection k u + b at the commands flown, not k and
        b apart, and a filter's k̂ can wander far outside [0, 1] (to -8 after a hard-over).
        The gain is therefore k̂ clipped to [0, 1] (no fault modelled amplifies a surface) and
        the offset is chosen so that the model reproduces the estimated deflection
        k̂ u_c + b̂ at the current command u_c. For a true k in [0, 1] both are exact.
        """
        k, b = np.asarray(k, dtype=float), np.asarray(b, dtype=float)
        gain = np.clip(k, 0.0, 1.0)
        trim = self.u_trim[:2]
        return gain, k * command + b - trim - gain * (command - trim)

    def gain(self, A, B):
        """LQR gain K (u = −K x) and Riccati solution of (A, B) with the model's weights."""
        P = scipy.linalg.solve_continuous_are(A, B, self.Q, self.R)
        P = 0.5 * (P + P.T)
        return np.linalg.solve(self.R, B.T @ P), P

    def steady_state(self, B, c, travel: float = 0.98, sideslip_weight: float = 100.0):
        """The state and control deviations (11,), (4,) that hold the model still
        (A x + B u + c = 0) at least running cost, with every control inside ``travel`` of its
        range (an active set: controls beyond it are fixed at it and the rest re-solved).

        Sideslip costs ``sideslip_weight`` times its running weight here: the drag table is
        V-shaped in |β|, so the linearisation at β = 0 (the mean of both slopes) sees no drag
        from it, and a trim that leans on sideslip bleeds energy the model does not know of.
        """
        n, m = N_REDUCED, 4
        low, high = self.control_low * travel, self.control_high * travel
        fixed = np.zeros(m, dtype=bool)
        value = np.zeros(m)
        for _ in range(m + 1):
            rows = np.flatnonzero(fixed)
            size = 2 * n + m + rows.size
            kkt = np.zeros((size, size))
            kkt[:n, :n], kkt[n : n + m, n : n + m] = self.Q, self.R
            kkt[2, 2] *= sideslip_weight
            kkt[n + m : 2 * n + m, :n], kkt[n + m : 2 * n + m, n : n + m] = self.A, B
            kkt[:n, n + m : 2 * n + m], kkt[n : n + m, n + m : 2 * n + m] = self.A.T, B.T
            for i, j in enumerate(rows):
                kkt[2 * n + m + i, n + j] = kkt[n + j, 2 * n + m + i] = 1.0
            rhs = np.concatenate([np.zeros(n + m), -c, value[rows]])
            solution = np.linalg.solve(kkt, rhs)
            x, u = solution[:n], solution[n : n + m]
            beyond = (u < low - 1e-12) | (u > high + 1e-12)
            if not beyond.any():
                return x, u
            fixed |= beyond
            value = np.clip(u, low, high) * fixed + value * ~beyond
        return x, u

    def to_action(self, control_deviation):
        """Environment action (4,) from a control deviation (4,)."""
        command = self.u_trim + _CONTROL_MAP @ np.asarray(control_deviation, dtype=float)
        return command_to_action(command, self.plant)


class TrimLQRPolicy:
    """Fault-unaware baseline: u = u_trim − K (x − x_trim), K the LQR of the nominal model.

    ``predict`` takes the 20-component estimate (the fault part is ignored) and returns the
    environment's action.
    """

    def __init__(self, model: LinearF15Model):
        self.model = model

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        x, _, _ = self.model.split(observation)
        action = self.model.to_action(-self.model.lqr_gain @ x)
        return np.clip(action, -1.0, 1.0).astype(np.float32), state


class FaultAdaptiveRHC:
    """Receding-horizon control on the linear model with the current fault estimate.

    Parameters
    ----------
    model : LinearF15Model
    horizon, degree, alpha
        Horizon (s) and Jacobi-Gauss-Lobatto grid of the pseudospectral solver. The default,
        1 s at N = 10 (Legendre), resolves the closed-loop roll and pitch transients (tail
        ratio < 0.25) and decides in about 6 ms.
    control_dt : float
        The environment's control period.
    fault_resolution : (float, float)
        The model is rebuilt (Riccati solution, re-trim) only when the effective gain moves by
        more than the first value or the offset by more than the second (rad) from those it
        was built with (see :meth:`LinearF15Model.effective_fault`); in between the solver
        reuses its factorisation.
    **options
        Further :class:`~controllers.rhc.RecedingHorizonPolicy` options (tol, max_iter, delay).

    Attributes
    ----------
    rhc : RecedingHorizonPolicy
        The wrapped policy; its ``logs`` hold latency, iterations and status per decision.
    """

    def __init__(
        self,
        model: LinearF15Model,
        *,
        horizon: float = 1.0,
        degree: int = 10,
        alpha: float = 0.0,
        control_dt: float = 0.02,
        fault_resolution: tuple = (0.05, 0.5 * np.pi / 180.0),
        **options,
    ):
        self.model, self.horizon = model, float(horizon)
        self.fault_resolution = fault_resolution
        self._built = None
        self.rebuilds = 0
        self.rhc = RecedingHorizonPolicy(
            self._problem,
            control_dt=control_dt,
            to_action=model.to_action,
            degree=degree,
            alpha=alpha,
            **options,
        )
        self._fault = (np.ones(2), np.zeros(2))
        self._command = model.u_trim[0]

    @property
    def logs(self) -> list:
        """The solver's decision logs (those of :attr:`rhc`)."""
        return self.rhc.logs

    def _problem(self, observation, time):
        gain, offset = self._fault
        if self._built is not None:
            (gain_built, offset_built), problem = self._built
            if np.all(np.abs(gain - gain_built) <= self.fault_resolution[0]) and np.all(
                np.abs(offset - offset_built) <= self.fault_resolution[1]
            ):
                return problem
        problem = self._build(gain, offset)
        self._built = ((gain, offset), problem)
        self.rebuilds += 1
        return problem

    def _build(self, gain, offset):
        A = self.model.A
        B, c = self.model.faulty(gain, offset)
        _, terminal = self.model.gain(A, B)
        x_ss, u_ss = self.model.steady_state(B, c)

        def dynamics(x, u, t):
            return x @ A.T + u @ B.T + c

        n = N_REDUCED

        def jacobians(x, u, t):
            rows = x.shape[0]
            return np.broadcast_to(A, (rows, n, n)), np.broadcast_to(B, (rows, n, 4))

        def no_curvature(x, u, t, lam):
            rows = x.shape[0]
            return np.zeros((rows, n, n)), np.zeros((rows, n, 4)), np.zeros((rows, 4, 4))

        return OptimalControlProblem(
            dynamics,
            n,
            4,
            self.horizon,
            self.model.Q,
            self.model.R,
            terminal_weight=terminal,
            terminal_target=x_ss,
            x_desired=x_ss,
            u_desired=u_ss,
            jacobians=jacobians,
            lagrangian_hessian=no_curvature,
        )

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        x, k, b = self.model.split(observation)
        if episode_start is not None and np.any(episode_start):
            self._command, self._built = self.model.u_trim[0], None
        self._fault = self.model.effective_fault(k, b, self._command)
        action, state = self.rhc.predict(x, state=state, episode_start=episode_start)
        self._command = action_to_command(action, self.model.plant)[0]
        return action, state


class PrivilegedObservation(gym.Wrapper):
    """Observation = the true state in filter coordinates and the true stabilator fault.

    For the oracle: an F15FaultEnv's ``info`` carries the true state and fault; this wrapper
    hands them to the policy in the 20-component layout of the filter's estimate.
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (N_FILTER_STATE + 4,), np.float64)

    @staticmethod
    def _privileged(info):
        fault = info["fault"]
        params = np.array([*(fault["k"][s] for s in SURFACE_NAMES),
                           *(fault["b"][s] for s in SURFACE_NAMES), 0.0, 0.0])  # fmt: skip
        return np.concatenate([to_filter_state(info["state"])[0], params[PARAMETER_INDEX]])

    def reset(self, **kwargs):
        _, info = self.env.reset(**kwargs)
        return self._privileged(info), info

    def step(self, action):
        _, reward, terminated, truncated, info = self.env.step(action)
        return self._privileged(info), reward, terminated, truncated, info


def srukf_factory(env: gym.Env) -> Callable[[], KalmanFilterBase]:
    """``make_filter()`` of fresh SR-UKFs on the estimation model of ``env`` (an
    ``F15FaultEnv``, possibly wrapped): its sensors, trim and control period, the applied
    action as the filter's input. The model is built once; each call makes one filter."""
    env = env.unwrapped
    estimator = F15EstimationModel(
        env.plant, env.config["sensors"], env.trim, dt=env.dt, action_input=True
    )
    return lambda: estimator.make_filter("srukf")
