"""Model-based baseline policies with SB3's ``predict`` interface (benchmark references)."""

import numpy as np

from tether_env.physics.rigid_tether import retrieval_feedback

__all__ = ["FeedbackLinearisedRetrieval"]


class FeedbackLinearisedRetrieval:
    """Feedback-linearised radial law for the tether retrieval environments.

    The tension cancels the radial dynamics of eq. (28) and imposes a damped second-order
    approach of Lambda to Lambda_f (:func:`tether_env.physics.rigid_tether.retrieval_feedback`)::

        u = Lambda [(theta' + 1)^2 + 3 cos^2 theta - 1] + w^2 (Lambda - Lambda_f)
            + 2 zeta w Lambda' - k Lambda theta'

    with zeta = 1 (critical damping). The last term slows the reel while the tether swings
    forward; without it (k = 0) retrieval pumps the libration: on the rigid environment the
    k = 0 law tumbles (|theta| > 90 deg) for w >= 0.6 at zeta = 1, and for w <= 0.4 it does not
    reach Lambda_f within the two orbits (final Lambda 0.08 at w = 0.4). The defaults w = 1,
    k = 2 retrieve the paper's task to Lambda = 0.050 with peak theta 31 deg and cost J = 9.94
    (the receding-horizon controller: 8.57).

    Parameters
    ----------
    env : gym.Env
        A tether retrieval environment with the full state as observation: its
        ``tension_to_action`` maps the tension to the normalised action and ``x_target[2]`` is
        Lambda_f.
    bandwidth : float
        w, the natural frequency of the imposed length dynamics (per nondimensional time).
    libration_gain : float
        k, the libration damping gain.
    """

    def __init__(self, env, *, bandwidth: float = 1.0, libration_gain: float = 2.0):
        task = env.unwrapped
        self.tension_to_action = task.tension_to_action
        self.lam_final = float(task.x_target[2])
        self.bandwidth = float(bandwidth)
        self.libration_gain = float(libration_gain)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """Actions for one observation (theta, theta', Lambda, Lambda') or a batch of rows."""
        obs = np.asarray(observation, dtype=float)
        theta, rate, lam, lam_rate = np.moveaxis(obs, -1, 0)
        u = retrieval_feedback(
            theta,
            rate,
            lam,
            lam_rate,
            lam_final=self.lam_final,
            bandwidth=self.bandwidth,
            libration_gain=self.libration_gain,
            cos=np.cos,
        )
        action = np.clip(self.tension_to_action(u), -1.0, 1.0).astype(np.float32)
        return action[..., None], state
