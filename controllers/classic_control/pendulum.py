"""A receding-horizon controller for Gymnasium's ``Pendulum-v1`` from the public API only
(docs/control_your_own_env.md): the model in the observed coordinates (a periodic angle), the
torque limit by a smooth saturation, and a swing-up first guess.
"""

import numpy as np

from controllers.pseudospectral import OptimalControlProblem
from controllers.pseudospectral.nodes import jgl_nodes
from controllers.rhc import RecedingHorizonPolicy

__all__ = ["PendulumModel", "pendulum_rhc", "swing_up_guess"]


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
