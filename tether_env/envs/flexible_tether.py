"""Tethered-subsatellite retrieval with the flexible, massive lumped-mass tether (the truth)."""

from typing import Any

import numpy as np

from tether_env.envs.tether_base import TetherRetrievalEnv
from tether_env.physics.flexible_tether import FlexibleTether

__all__ = ["FlexibleTetherRetrievalEnv"]


class FlexibleTetherRetrievalEnv(TetherRetrievalEnv):
    """Retrieve a subsatellite on a flexible tether with mass, by tension control.

    ## Description

    The truth plant of Williams (2005): the tether is ``n_beads`` point masses (default 5,
    the last the 500 kg subsatellite) joined by tension-only Kelvin-Voigt springs (EA = 60 kN,
    1 kg/km, 20 km), in exact central gravity relative to a platform on a circular 400 km
    orbit, with a tension-controlled deployer that takes in beads as they arrive (see
    :mod:`tether_env.physics.flexible_tether`). A controller designed on the rigid rod of
    eq. (28) meets the tether's 4 % mass, its stretch and bow, and exact gravity.

    The observation, the reward and its objective, the action map and the termination tests
    are those of :class:`tether_env.envs.rigid_tether.RigidTetherRetrievalEnv`, on the
    rigid-equivalent state of the subsatellite: theta = atan2(y, x), Lambda = |r| / L and
    their rates (the range and line of sight a controller can measure). The running cost is
    integrated on that true state with the integrator's own quadrature, so the return of a
    complete episode is exactly -J of the true trajectory.

    ## Action Space

    ``Box(-1, 1, (1,), float32)``, mapped to the deployer tension u in [0, u_max].

    ## Observation Space

    (theta, theta', Lambda, Lambda') of the subsatellite, or ``observation="measurement"``:
    range, line of sight, reel length (the unstretched deployed length) and reel rate.

    ## Rewards

    As for the rigid environment: the return is -J with the paper's objective.

    ## Starting State

    The static equilibrium along the local vertical at deployed length Lambda_0 (20 km:
    Lambda = 1.00065 after 13 m of stretch; the hold tension is 3.0530 with exact gravity),
    rotated to theta_0 and given the rigid-body rates (theta'_0, Lambda'_0) of the initial
    state (default (0, 0, 1, 0)). ``info["hold_tension"]`` is the equilibrium tension.

    ## Episode End

    As for the rigid environment: terminated at 4 pi (``"episode_end"``) or when the tether is
    lost (``"reeled_in"``, ``"tumbling"``, ``"overdeployed"``, ``"diverged"``); never truncated.

    ## Arguments

    The rigid environment's (except ``substeps``), plus ``n_beads=5``, ``gravity="exact"``
    (or ``"hill"``), ``damping_ratio=0.05``, ``integrator="verlet"`` (or ``"rk4"``),
    ``step_factor=0.8`` (fraction of the stability limit: the accuracy/speed knob),
    ``capture_fraction=0.1``, ``three_dimensional=False``. ``parameters``
    (:class:`TetherParameters`) sets EA, density, subsatellite mass, length and altitude of
    the truth (parameter mismatch against the nondimensional rigid model).

    ``info`` adds: ``positions`` and ``velocities`` (the beads, row 0 the deployer),
    ``n_beads``, ``reeled_mass``, ``deployed_length``, ``tip_tension`` (nondimensional, the
    segment at the subsatellite), ``beads_reeled`` and ``substeps`` (this step).

    ## Version History

    * v0: initial version; ``episode_time`` (was ``episode_length``), ``info["step_cost"]``
      (was ``info["cost"]``), the end as a termination and the loss charges as in the rigid
      environment.
    """

    def __init__(
        self,
        render_mode: str | None = None,
        n_beads: int = 5,
        gravity: str = "exact",
        damping_ratio: float = 0.05,
        integrator: str = "verlet",
        step_factor: float = 0.8,
        capture_fraction: float = 0.1,
        three_dimensional: bool = False,
        **kwargs: Any,
    ):
        super().__init__(render_mode=render_mode, **kwargs)
        self.tether = FlexibleTether(
            self.parameters,
            n_beads=n_beads,
            gravity=gravity,
            damping_ratio=damping_ratio,
            integrator=integrator,
            step_factor=step_factor,
            capture_fraction=capture_fraction,
            three_dimensional=three_dimensional,
        )
        self._last_sample = None
        self.hold_tension = float("nan")

    def _reset_plant(self, x0: np.ndarray) -> None:
        theta, rate, lam, lam_rate = (float(v) for v in x0)
        self.hold_tension = self.tether.reset_equilibrium(lam, theta, rate, lam_rate)
        self._last_sample = None
        self._state = self.tether.rigid_state()

    def _advance(self, u: float, dt: float) -> tuple[float, bool]:
        with np.errstate(all="ignore"):  # a diverging plant is reported, not warned about
            self._last_sample = self.tether.advance(u, dt, self.state_cost)
            try:
                self._state = self.tether.rigid_state()
            except ZeroDivisionError:  # the subsatellite at the deployer: reported as diverged
                self._state = (float("nan"),) * 4
        return self._last_sample.cost, self._last_sample.slack

    def _plant_info(self) -> dict:
        tether, sample = self.tether, self._last_sample
        if sample is None:
            tensions = tether.segment_tensions()
            tip_tension = float(tensions[-1]) if tensions.size else self._tension
        else:
            tip_tension = sample.tip_tension
        return {
            "positions": tether.positions,
            "velocities": tether.velocities,
            "n_beads": tether.n_beads,
            "reeled_mass": tether.reeled_mass,
            "deployed_length": tether.deployed_length,
            "tip_tension": tip_tension,
            "hold_tension": self.hold_tension,
            "beads_reeled": 0 if sample is None else sample.beads_reeled,
            "substeps": 0 if sample is None else sample.substeps,
        }

    def _tether_points(self) -> np.ndarray:
        return self.tether.positions[:, :2]

    def _measurement_truth(self) -> dict:
        theta, _, lam, _ = self._state
        return {
            "range": lam,
            "line_of_sight": theta,
            "reel_length": self.tether.deployed_length,
            "reel_rate": self.tether.reel_rate,
        }
