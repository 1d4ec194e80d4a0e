"""Receding-horizon controllers for two of Gymnasium's classic-control tasks,
``MountainCarContinuous-v0`` and ``Pendulum-v1``, built from the public API only:
:class:`~controllers.pseudospectral.OptimalControlProblem` with ``control_bounds``,
:class:`~controllers.rhc.RecedingHorizonPolicy` with ``state_from_obs`` and ``initial_guess``.

The physical constants are read from the environment instance (``env.unwrapped``), except the
mountain car's slope coefficient, a literal in its ``step``. docs/control_your_own_env.md
derives both problems.
"""

import numpy as np
from scipy.special import expit

from controllers.pseudospectral import OptimalControlProblem
from controllers.pseudospectral.nodes import jgl_nodes
from controllers.rhc import RecedingHorizonPolicy

__all__ = [
    "MOUNTAIN_CAR_SLOPE",
    "MountainCarModel",
    "PendulumModel",
    "mountain_car_rhc",
    "pendulum_rhc",
    "pumping_guess",
    "swing_up_guess",
]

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


class PendulumModel:
    """Gymnasium's pendulum in the coordinates it is observed in, (cos th, sin th, w) with th
    from upright, time in seconds (the environment's dt per step):

        cos' = -sin w,  sin' = cos w,  w' = (3 g / 2 l) sin + (3 / m l^2) tau(c),

    with the torque saturated smoothly in the model, tau(c) = tau_max tanh(c / tau_max), c
    the solver's control. The angle's two coordinates make a quadratic cost periodic,
    (cos - 1)^2 + sin^2 = 2 (1 - cos th), and keep the state continuous where th passes
    through the bottom (where a normalised angle jumps by 2 pi between two decisions).

    The saturation replaces ``control_bounds`` here: from a hanging start the bounded
    (semismooth Newton) solve diverged from a bang-bang swing-up guess, the smooth model
    converges (docs/control_your_own_env.md). The plan's torque is inside the action space by
    construction.
    """

    def __init__(self, env):
        pendulum = env.unwrapped
        self.gravity_gain = 3.0 * pendulum.g / (2.0 * pendulum.l)
        self.torque_gain = 3.0 / (pendulum.m * pendulum.l**2)
        self.dt = float(pendulum.dt)
        self.max_torque = float(pendulum.max_torque)
        self.action_space = pendulum.action_space

    def torque(self, control):
        """tau(c) = tau_max tanh(c / tau_max): the action of a control."""
        return self.max_torque * np.tanh(control / self.max_torque)

    def control_of(self, torque):
        """The control of a torque strictly inside the bounds (the inverse of :meth:`torque`)."""
        return self.max_torque * np.arctanh(torque / self.max_torque)

    def dynamics(self, x, u, t):
        cos, sin, rate = x[:, 0], x[:, 1], x[:, 2]
        accel = self.gravity_gain * sin + self.torque_gain * self.torque(u[:, 0])
        return np.column_stack([-sin * rate, cos * rate, accel])

    def jacobians(self, x, u, t):
        cos, sin, rate = x[:, 0], x[:, 1], x[:, 2]
        a = np.zeros((len(x), 3, 3))
        a[:, 0, 1], a[:, 0, 2] = -rate, -sin
        a[:, 1, 0], a[:, 1, 2] = rate, cos
        a[:, 2, 1] = self.gravity_gain
        b = np.zeros((len(x), 3, 1))
        # sech^2 = 1 - tanh^2, without cosh's overflow at large controls.
        b[:, 2, 0] = self.torque_gain * (1.0 - np.tanh(u[:, 0] / self.max_torque) ** 2)
        return a, b

    def lagrangian_hessian(self, x, u, t, lam):
        rows = len(x)
        h_xx = np.zeros((rows, 3, 3))
        h_xx[:, 1, 2] = h_xx[:, 2, 1] = -lam[:, 0]  # of -sin w
        h_xx[:, 0, 2] = h_xx[:, 2, 0] = lam[:, 1]  # of cos w
        tanh = np.tanh(u[:, 0] / self.max_torque)
        h_uu = np.zeros((rows, 1, 1))
        h_uu[:, 0, 0] = -2.0 * lam[:, 2] * self.torque_gain / self.max_torque * tanh * (1 - tanh**2)
        return h_xx, np.zeros((rows, 3, 1)), h_uu

    def state_from_obs(self, observation):
        """(cos th, sin th, w) with w moved half a step forward as for the mountain car
        (semi-implicit Euler: the observed rate is the mean over the step just taken)."""
        cos, sin, rate = (float(value) for value in observation)
        return np.array([cos, sin, rate + 0.5 * self.dt * self.gravity_gain * sin])


def pendulum_rhc(env, *, horizon: float = 3.0, degree: int = 40, **options):
    """The receding-horizon policy for ``Pendulum-v1``.

    The environment's cost per step th^2 + 0.1 w^2 + 0.001 u^2 divided by dt is the running
    cost, with th^2 replaced by its periodic counterpart 2 (1 - cos th) = (cos - 1)^2 +
    sin^2 (equal to fourth order at upright, 4 against pi^2 at the bottom): Q = diag(2, 2,
    0.2) / dt about (1, 0, 0), R = 0.002 / dt on the control c of the saturated torque
    (|tau| <= |c|: the torque's cost is slightly overstated). The terminal weight is the
    upright's LQR cost-to-go (the continuous Riccati solution of the linearisation in
    (th, w)), with its th^2 weight on (cos - 1)^2 + sin^2. The first plan of an episode starts
    from :func:`swing_up_guess`.
    """
    from scipy.linalg import solve_continuous_are

    model = PendulumModel(env)
    q_angle = np.diag([2.0, 0.2]) / model.dt
    r = np.array([[0.002 / model.dt]])
    a = np.array([[0.0, 1.0], [model.gravity_gain, 0.0]])
    b = np.array([[0.0], [model.torque_gain]])
    riccati = solve_continuous_are(a, b, q_angle, r)
    riccati = 0.5 * (riccati + riccati.T)
    terminal = np.zeros((3, 3))
    terminal[0, 0] = riccati[0, 0]
    terminal[1:, 1:] = riccati
    upright = [1.0, 0.0, 0.0]
    problem = OptimalControlProblem(
        model.dynamics,
        3,
        1,
        horizon,
        Q=np.diag([2.0, 2.0, 0.2]) / model.dt,
        R=r,
        terminal_weight=terminal,
        terminal_target=upright,
        x_desired=upright,
        jacobians=model.jacobians,
        lagrangian_hessian=model.lagrangian_hessian,
    )
    gain = np.linalg.solve(r, b.T @ riccati)[0]
    alpha = options.pop("alpha", 0.0)
    nodes = horizon * 0.5 * (jgl_nodes(degree, alpha, alpha) + 1.0)

    def guess(state, time):
        return swing_up_guess(model, state, nodes, gain)

    return RecedingHorizonPolicy.for_action_space(
        problem,
        model.action_space,
        control_dt=model.dt,
        to_action=model.torque,
        state_from_obs=model.state_from_obs,
        initial_guess=guess,
        degree=degree,
        alpha=alpha,
        **options,
    )


def swing_up_guess(model: PendulumModel, state, nodes, gain, capture: float = 0.5):
    """A first plan: the environment's step map under energy pumping, torque tau_max
    sign((E_up - E) w) with E = w^2 / 2 + (3 g / 2 l) cos th (E_up at rest upright), and the
    LQR law -gain (th, w) once |th| < ``capture``; both saturated. Returns nodal states and
    controls (the torques mapped back to controls, kept within 96 % of the bound where the
    inverse of the saturation is finite)."""
    theta, rate = float(np.arctan2(state[1], state[0])), float(state[2])
    steps = int(np.ceil(nodes[-1] / model.dt))
    states, torques = [(theta, rate)], []
    for _ in range(steps):
        wrapped = (theta + np.pi) % (2.0 * np.pi) - np.pi
        if abs(wrapped) < capture:
            torque = -gain @ np.array([wrapped, rate])
        else:
            deficit = model.gravity_gain * (1.0 - np.cos(theta)) - 0.5 * rate**2
            torque = model.max_torque * (np.sign(deficit * rate) or 1.0)
        torque = float(np.clip(torque, -model.max_torque, model.max_torque))
        rate = rate + (model.gravity_gain * np.sin(theta) + model.torque_gain * torque) * model.dt
        theta = theta + rate * model.dt
        states.append((theta, rate))
        torques.append(torque)
    torques.append(torques[-1])
    at = np.minimum(np.round(nodes / model.dt).astype(int), steps)
    angles, rates = np.array(states)[at].T
    inside = np.clip(np.array(torques)[at], -0.96 * model.max_torque, 0.96 * model.max_torque)
    return (
        np.column_stack([np.cos(angles), np.sin(angles), rates]),
        model.control_of(inside)[:, None],
    )


BUILDERS = {"MountainCarContinuous-v0": mountain_car_rhc, "Pendulum-v1": pendulum_rhc}
"""The receding-horizon policy of each supported task id."""


def evaluate(env_id: str, episodes: int, seed_start: int = 0, progress=None) -> dict:
    """Mean return of the task's receding-horizon policy over the seeds seed_start,
    seed_start + 1, ... with ``stable_baselines3.common.evaluation.evaluate_policy``
    (deterministic, one episode per seed on a one-environment DummyVecEnv), and its solver's
    figures. ``progress(episode_return)`` is called after every episode.

    Returns a dict: ``returns`` (per seed), ``episode_lengths``, ``latency_ms`` (every
    decision), ``decisions``, ``converged`` (share of decisions whose solve converged, retries
    included), ``failures``, ``fallbacks``, ``retries``, ``clipped_actions``, and the
    ``trajectories`` (observations of every episode) for the plots.
    """
    import gymnasium as gym
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy

    policy = BUILDERS[env_id](gym.make(env_id))
    vec = make_vec_env(env_id, n_envs=1)
    returns, lengths, trajectories = [], [], []

    def record(local, _globals):
        trajectories[-1].append(np.array(local["observations"][0], dtype=float))

    for seed in range(seed_start, seed_start + episodes):
        vec.seed(seed)
        trajectories.append([])
        episode_returns, episode_lengths = evaluate_policy(
            policy, vec, n_eval_episodes=1, deterministic=True, return_episode_rewards=True,
            callback=record,
        )  # fmt: skip
        returns.append(float(episode_returns[0]))
        lengths.append(int(episode_lengths[0]))
        if progress is not None:
            progress(returns[-1])
    (log,) = policy.logs
    return {
        "returns": returns,
        "episode_lengths": lengths,
        "latency_ms": 1e3 * np.array(log.latency),
        "decisions": len(log.status),
        "converged": 1.0 - log.failures / len(log.status),
        "failures": log.failures,
        "fallbacks": log.fallbacks,
        "retries": log.retries,
        "clipped_actions": log.clipped_actions,
        "trajectories": [np.array(t) for t in trajectories],
    }
