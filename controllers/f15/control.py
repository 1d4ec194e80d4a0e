"""Controllers that hold the F-15 through a stabilator fault, all as SB3-style policies.

All three act on the same 20-component input, laid out like the estimate of
:class:`controllers.f15.F15EstimationModel`: 16 flight states in Euler coordinates and
the gain k and offset b of both stabilator halves. Fed by a filter
(:class:`controllers.in_the_loop.FilterInTheLoop`) that input is the estimate; fed by
:class:`PrivilegedObservation` it is the true state and the true fault (the oracle).

Prior model: :class:`~controllers.f15.linear.LinearF15Model`, the aircraft linearised at
trim. The nonlinear model (16 Euler-coordinate states, numerical Jacobians and Lagrangian
Hessians) took 0.45 s for one Newton iteration at N = 10 (measured on the shared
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

from controllers.evaluation import Diagnostics
from controllers.f15.estimation import (
    N_FILTER_STATE,
    PARAMETER_INDEX,
    F15EstimationModel,
    to_filter_state,
)
from controllers.f15.linear import N_REDUCED, LinearF15Model
from controllers.filters.base import KalmanFilterBase
from controllers.pseudospectral import OptimalControlProblem
from controllers.rhc import RecedingHorizonPolicy
from tether_env.envs.f15_fault import (
    action_to_command,
)

__all__ = [
    "FaultAdaptiveRHC",
    "LinearF15Model",
    "PrivilegedObservation",
    "TrimLQRPolicy",
    "srukf_factory",
]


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
        Resolution of the fault estimate in gain and in deflection (rad). The model is rebuilt
        (Riccati solution, re-trim) only when the modelled gain moves by more than the first
        value or the offset by more than the second from those it was built with; in between
        the solver reuses its factorisation. The second value is also the deflection that a
        half's estimate must depart from a healthy surface's before it counts as evidence of a
        fault (see :meth:`confirm_fault`).
    fault_confirmation : float
        Evidence (rad s) that confirms a half as faulty: the departure of its estimated
        deflection beyond the resolution, integrated over time (:meth:`confirm_fault`). The
        default, 0.03° s, is 1.5 decisions at 1° beyond the resolution. On the training seeds
        100-119 the most a healthy half's estimate gathered was 0.019° s after a lock; the
        hard-over's half confirms within 0.06 s of the onset, the loss of effectiveness's within
        0.10 s. In a hard-over's transient the healthy half's estimate absorbs part of the
        faulty one's and confirms on 11 of those 20 seeds; it is then flown as estimated.
    **options
        Further :class:`~controllers.rhc.RecedingHorizonPolicy` options (tol, max_iter, delay).

    Attributes
    ----------
    rhc : RecedingHorizonPolicy
        The wrapped policy; its ``logs`` hold latency, iterations and status per decision.
    fault_evidence : ndarray (2,)
        Each stabilator half's evidence of a fault in this episode (rad s).
    confirmed : ndarray of bool (2,)
        The halves currently modelled as faulty.
    rebuilds : int
        Models built (Riccati solution and re-trim) since construction.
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
        fault_confirmation: float = 0.03 * np.pi / 180.0,
        **options,
    ):
        if not np.isfinite(fault_confirmation) or fault_confirmation < 0:
            raise ValueError(f"fault_confirmation must be >= 0 (rad s), got {fault_confirmation}")
        self.model, self.horizon = model, float(horizon)
        self.fault_resolution = fault_resolution
        self.fault_confirmation = float(fault_confirmation)
        self.control_dt = float(control_dt)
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
        self.fault_evidence = np.zeros(2)
        self.confirmed = np.zeros(2, dtype=bool)

    @property
    def logs(self) -> list:
        """The solver's decision logs (those of :attr:`rhc`)."""
        return self.rhc.logs

    def diagnostics(self) -> Diagnostics:
        """Those of :attr:`rhc`."""
        return self.rhc.diagnostics()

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

    def confirm_fault(self, k, b, command) -> np.ndarray:
        """Add this decision's estimate to each half's fault evidence; return which halves are
        confirmed faulty (2,).

        The evidence is a one-sided CUSUM of the departure of the estimated deflection from a
        healthy surface's, d = k̂ u + b̂ − u at the command u flown: it grows by
        (|d| − r) dt, r the deflection resolution, and never falls below zero. A half is
        confirmed once its evidence exceeds :attr:`fault_confirmation` and stays confirmed
        until the evidence is spent down to zero. Without excitation the filter fixes only the
        deflection at the commands flown, and its noise (about 0.15° rms) crosses r now and then
        for a decision or a few; modelled at every crossing, that noise entered the re-trim
        twice per crossing (on and off) and cost more than the LQR after a lock. A hard-over
        (d ≈ 13°) or a loss of effectiveness (d ≈ 3°) builds the evidence within a few
        decisions.
        """
        departure = np.abs(np.asarray(k) * command + np.asarray(b) - command)
        excess = (departure - self.fault_resolution[1]) * self.control_dt
        self.fault_evidence = np.maximum(self.fault_evidence + excess, 0.0)
        self.confirmed = (self.fault_evidence > self.fault_confirmation) | (
            self.confirmed & (self.fault_evidence > 0.0)
        )
        return self.confirmed.copy()

    def model_fault(self, k, b, command, faulty):
        """(gain, offset) of each stabilator half for :meth:`LinearF15Model.faulty`, from the
        estimated k, b, the current stabilator command and which halves are ``faulty``.

        A faulty half gets :meth:`LinearF15Model.effective_fault` (the clipped gain and the
        offset that reproduce k̂ u + b̂ at the command); a healthy one gain 1 and offset 0.
        """
        gain, offset = self.model.effective_fault(k, b, command)
        faulty = np.asarray(faulty, dtype=bool)
        return np.where(faulty, gain, 1.0), np.where(faulty, offset, 0.0)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        x, k, b = self.model.split(observation)
        if episode_start is not None and np.any(episode_start):
            self._command, self._built = self.model.u_trim[0], None
            self.fault_evidence, self.confirmed = np.zeros(2), np.zeros(2, dtype=bool)
        faulty = self.confirm_fault(k, b, self._command)
        self._fault = self.model_fault(k, b, self._command, faulty)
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
        parameters = info["fault_parameters"][PARAMETER_INDEX]
        return np.concatenate([to_filter_state(info["state"])[0], parameters])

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
