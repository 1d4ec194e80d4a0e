"""A receding-horizon controller for Gymnasium's ``MountainCarContinuous-v0`` from the public
API only (docs/control_your_own_env.md derives the problem): the energy as a state, the wall
and the goal in the model, the bounded force, and a pumping first guess.

The physical constants are read from the environment instance (``env.unwrapped``), except the
slope coefficient, a literal in its ``step``.
"""

import numpy as np
from scipy.special import expit

from controllers.pseudospectral import OptimalControlProblem
from controllers.pseudospectral.nodes import jgl_nodes
from controllers.rhc import RecedingHorizonPolicy

__all__ = ["MOUNTAIN_CAR_SLOPE", "MountainCarModel", "mountain_car_rhc", "pumping_guess"]

MOUNTAIN_CAR_SLOPE = 0.0025
"""v <- v + power u - MOUNTAIN_CAR_SLOPE cos(3 x) per step in gymnasium's
``Continuous_MountainCarEnv.step`` (a literal there, not an attribute)."""


class MountainCarModel:
    """The mountain car as a continuous-time model with one time unit per environment step.

    States (x, v, e): position, velocity and mechanical energy
    e = (v^2 / 2 + (c / 3)(sin 3x + 1)) / E_goal, scaled so that e = 1 at rest on the goal
    position (c: :data:`MOUNTAIN_CAR_SLOPE`). Without the wall
    x' = v, v' = p u - c cos 3x, e' = p u v / E_goal. The left wall stops the car (v = 0 at
    x = min_position): the model replaces that inelastic stop by a drag k(x) v that acts only
    beyond the wall, k = wall_drag * w * log(1 + exp((x_min - x) / w)), so that the energy a
    swing into the wall loses is visible to the optimiser (analytic derivatives: the model
    takes real input only).

    The episode ends on the goal, and so does the model's motion: every rate is multiplied by
    the gate g(x) = 1 / (1 + exp((x - x_goal - goal_margin) / goal_width)), which closes just
    beyond the goal and freezes the state there. Without it the plan cannot tell arriving from
    passing: it keeps the energy target by holding the car still on the slope below the goal
    with a constant force (4 of seeds 6 to 21), since letting it roll back would lose
    the energy at the wall.
    """

    def __init__(
        self,
        env,
        *,
        wall_drag: float = 5.0,
        wall_width: float = 0.02,
        goal_margin: float = 0.01,
        goal_width: float = 0.005,
    ):
        car = env.unwrapped
        self.power = float(car.power)
        self.slope = MOUNTAIN_CAR_SLOPE
        self.goal = float(car.goal_position)
        self.wall = float(car.min_position)
        self.wall_drag, self.wall_width = float(wall_drag), float(wall_width)
        self.gate_at, self.goal_width = self.goal + float(goal_margin), float(goal_width)
        self.goal_energy = self.slope / 3.0 * (np.sin(3.0 * self.goal) + 1.0)
        self.action_space = car.action_space

    def energy(self, x, v):
        """e of positions and velocities (scaled: 1 at rest on the goal)."""
        return (0.5 * v * v + self.slope / 3.0 * (np.sin(3.0 * x) + 1.0)) / self.goal_energy

    def _drag(self, x):
        """k(x), k'(x), k''(x) of the wall's drag."""
        z = (self.wall - x) / self.wall_width
        s = expit(z)
        k = self.wall_drag * self.wall_width * np.logaddexp(0.0, z)
        return k, -self.wall_drag * s, self.wall_drag * s * (1.0 - s) / self.wall_width

    def _gate(self, x):
        """g(x), g'(x), g''(x) of the goal's gate."""
        g = expit((self.gate_at - x) / self.goal_width)
        dg = -g * (1.0 - g) / self.goal_width
        return g, dg, -dg * (1.0 - 2.0 * g) / self.goal_width

    def dynamics(self, x, u, t):
        return self._gate(x[:, 0])[0][:, None] * self._free_dynamics(x, u)

    def jacobians(self, x, u, t):
        g, dg, _ = self._gate(x[:, 0])
        a, b = self._free_jacobians(x, u)
        a = g[:, None, None] * a
        a[:, :, 0] += dg[:, None] * self._free_dynamics(x, u)
        return a, g[:, None, None] * b

    def lagrangian_hessian(self, x, u, t, lam):
        """sum_i lam_i Hess(g f_i) = g sum_i lam_i Hess f_i + the products of g's derivatives
        (in x only) with the gradient of lam . f, and g'' lam . f."""
        g, dg, ddg = self._gate(x[:, 0])
        a, b = self._free_jacobians(x, u)
        h_xx, h_xu, h_uu = (g[:, None, None] * h for h in self._free_hessian(x, u, lam))
        grad_x = np.einsum("ki,kij->kj", lam, a)  # d(lam . f)/dx
        grad_u = np.einsum("ki,kij->kj", lam, b)
        h_xx[:, 0, :] += dg[:, None] * grad_x
        h_xx[:, :, 0] += dg[:, None] * grad_x
        h_xx[:, 0, 0] += ddg * np.einsum("ki,ki->k", lam, self._free_dynamics(x, u))
        h_xu[:, 0, :] += dg[:, None] * grad_u
        return h_xx, h_xu, h_uu

    def _free_dynamics(self, x, u):
        """The rates without the goal's gate."""
        position, v, force = x[:, 0], x[:, 1], u[:, 0]
        k = (
            self.wall_drag
            * self.wall_width
            * np.logaddexp(0.0, (self.wall - position) / self.wall_width)
        )
        accel = self.power * force - self.slope * np.cos(3.0 * position) - k * v
        return np.column_stack([v, accel, (self.power * force - k * v) * v / self.goal_energy])

    def _free_jacobians(self, x, u):
        position, v, force = x[:, 0], x[:, 1], u[:, 0]
        k, dk, _ = self._drag(position)
        rows = len(position)
        a = np.zeros((rows, 3, 3))
        a[:, 0, 1] = 1.0
        a[:, 1, 0] = 3.0 * self.slope * np.sin(3.0 * position) - dk * v
        a[:, 1, 1] = -k
        a[:, 2, 0] = -dk * v * v / self.goal_energy
        a[:, 2, 1] = (self.power * force - 2.0 * k * v) / self.goal_energy
        b = np.zeros((rows, 3, 1))
        b[:, 1, 0] = self.power
        b[:, 2, 0] = self.power * v / self.goal_energy
        return a, b

    def _free_hessian(self, x, u, lam):
        position, v = x[:, 0], x[:, 1]
        k, dk, ddk = self._drag(position)
        lam_v, lam_e = lam[:, 1], lam[:, 2] / self.goal_energy
        rows = len(position)
        h_xx = np.zeros((rows, 3, 3))
        h_xx[:, 0, 0] = lam_v * (9.0 * self.slope * np.cos(3.0 * position) - ddk * v)
        h_xx[:, 0, 0] -= lam_e * ddk * v * v
        h_xx[:, 0, 1] = h_xx[:, 1, 0] = -(lam_v + 2.0 * lam_e * v) * dk
        h_xx[:, 1, 1] = -2.0 * lam_e * k
        h_xu = np.zeros((rows, 3, 1))
        h_xu[:, 1, 0] = lam_e * self.power
        return h_xx, h_xu, np.zeros((rows, 1, 1))

    def state_from_obs(self, observation):
        """(x, v, e) at the observation's time.

        The environment steps by semi-implicit Euler (v first, then x += v), so its v is the
        mean velocity over the step just taken: the velocity half a step earlier. Half a step
        of the slope's acceleration brings it to the observation's time (the force's half step,
        1e-3 at most against velocities of 1e-2, is left out: the next force is not known)."""
        x = float(observation[0])
        v = float(observation[1]) - 0.5 * self.slope * np.cos(3.0 * x)
        return np.array([x, v, self.energy(x, v)])


def mountain_car_rhc(
    env,
    *,
    horizon: float = 150.0,
    degree: int = 30,
    energy_target: float = 1.05,
    terminal_weight: float = 100.0,
    max_iter: int = 30,
    **options,
) -> RecedingHorizonPolicy:
    """The receding-horizon policy for ``MountainCarContinuous-v0``.

    Objective over [t, t + horizon] (in steps): the environment's own energy cost,
    sum 0.1 u^2 = 1/2 int R u^2 with R = 0.2, plus 1/2 S (e(t + T) - energy_target)^2 on the
    scaled energy: a target phase-free in the swing (any point of the orbit with enough energy
    reaches the goal), above 1 (at rest on the goal): the goal's gate freezes the model's car
    there, so the excess is speed on arrival. The weight S is moderate: with S = 1000 (target
    1.01) letting the car roll back and lose energy at the wall cost the plan more than holding
    it still below the goal with a constant force: about 9 of 100 seeds stopped there. Bounds
    |u| <= 1, the action space. The first plan of an episode starts from
    :func:`pumping_guess`, a simulated pumping u = g v. ``options`` go to
    :class:`RecedingHorizonPolicy` (``max_iter``, ``tol``, ...).
    """
    model = MountainCarModel(env)
    problem = OptimalControlProblem(
        model.dynamics,
        3,
        1,
        horizon,
        Q=np.zeros((3, 3)),
        R=0.2,
        terminal_weight=[[terminal_weight]],
        terminal_map=[[0.0, 0.0, 1.0]],
        terminal_target=[energy_target],
        jacobians=model.jacobians,
        lagrangian_hessian=model.lagrangian_hessian,
        control_bounds=(model.action_space.low, model.action_space.high),
    )
    alpha = options.pop("alpha", 0.0)
    nodes = horizon * 0.5 * (jgl_nodes(degree, alpha, alpha) + 1.0)

    def guess(state, time):
        return pumping_guess(model, state, nodes, energy_target, terminal_weight)

    return RecedingHorizonPolicy.for_action_space(
        problem,
        model.action_space,
        control_dt=1.0,
        state_from_obs=model.state_from_obs,
        initial_guess=guess,
        degree=degree,
        alpha=alpha,
        max_iter=max_iter,
        **options,
    )


def pumping_guess(model: MountainCarModel, state, nodes, energy_target, terminal_weight):
    """A first plan: the environment's step map under u = g v (the force in phase with the
    velocity pumps energy at the rate p g v^2), at the gain g for which the final energy
    matches the plan's own optimality condition.

    With u = g v the stationarity of the Hamiltonian holds with the energy's costate
    lambda_e = -R g E_goal / p, and the terminal condition lambda_e = S (e_T - target) then
    asks for e_T = target - R g E_goal / (p S). The gains are simulated all at once; the
    first that reaches that energy is taken (the largest if none does).
    """
    gains = np.geomspace(0.3, 300.0, 200)
    x = np.full(gains.shape, state[0])
    v = np.full(gains.shape, state[1])
    steps = int(np.ceil(nodes[-1]))
    xs, vs = [x], [v]
    for _ in range(steps):
        v = v + model.power * np.clip(gains * v, -1.0, 1.0) - model.slope * np.cos(3.0 * x)
        x = x + v
        xs.append(x)
        vs.append(v)
    xs, vs = np.array(xs), np.array(vs)
    needed = energy_target - 0.2 * gains * model.goal_energy / (model.power * terminal_weight)
    reached = model.energy(xs[-1], vs[-1]) >= needed
    best = int(np.argmax(reached)) if reached.any() else len(gains) - 1
    at = np.minimum(np.round(nodes).astype(int), steps)
    x_nodes, v_nodes = xs[at, best], vs[at, best]
    states = np.column_stack([x_nodes, v_nodes, model.energy(x_nodes, v_nodes)])
    return states, np.clip(gains[best] * v_nodes, -1.0, 1.0)[:, None]
