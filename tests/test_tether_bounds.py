"""The tether controller plans within the reel's tensions (0 <= u <= u_max).

Checked: the bounded plan respects the bounds exactly where the paper's unbounded plan asks
for more than the reel gives; where they never bind the two variants fly the same retrieval;
and with a weaker reel the bounded controller flies its plan without any action clipped.
"""

import gymnasium as gym
import numpy as np
import pytest

import tether_env  # noqa: F401  (registers the environments)
from controllers.evaluation import rollout
from controllers.pseudospectral import solve_ocp
from controllers.tether import task_problem, tether_rhc

RIGID = "tether_env/RigidTetherRetrieval-v0"


def test_the_default_controller_bounds_the_tension_by_the_reel():
    task = gym.make(RIGID, u_max=5.0).unwrapped
    low, high = tether_rhc(task)._problem.control_bounds
    assert (low.tolist(), high.tolist()) == ([0.0], [5.0])
    assert tether_rhc(task, tension_bounds=False)._problem.control_bounds is None


def test_a_binding_bound_is_met_exactly_where_the_paper_plan_exceeds_it():
    # From the paper's start the first plan pulls with up to ~6.2: a 4.0 reel cannot.
    task = gym.make(RIGID, u_max=4.0).unwrapped
    x0 = np.array([0.0, 0.0, 1.0, 0.0])
    paper = solve_ocp(task_problem(task, tension_bounds=False), x0, alpha=0.94, beta=0.94)
    bounded = solve_ocp(task_problem(task), x0, alpha=0.94, beta=0.94)
    assert paper.success and bounded.success, (paper.message, bounded.message)
    assert paper.u.max() > 4.5
    assert bounded.u.min() >= 0.0 and bounded.u.max() == 4.0
    assert np.array_equal(bounded.active[:, 0], bounded.u[:, 0] == 4.0)
    assert bounded.cost > paper.cost  # the bound costs something


@pytest.mark.parametrize("u_max", [8.0, 4.0])
def test_both_variants_fly_the_same_retrieval_when_the_plan_fits_the_reel(u_max):
    """At the paper's reel (8) only some plans reach a bound (zero tension, late in their
    horizon: 93 of 1,257); at 4 the first plans also pull at the bound, and clipping the
    unbounded plan is then about as good as planning within the bound. Measured: J equal to
    2e-6 relative at 8, 1e-7 at 4; the tolerance is 50x that."""
    env = gym.make(RIGID, u_max=u_max)
    costs = []
    for bounds in (True, False):
        episode = rollout(env, tether_rhc(env, tension_bounds=bounds), seed=0)
        assert episode.infos[-1]["termination_reason"] == "episode_end"
        assert not any(info["action_clipped"] for info in episode.infos[1:])
        costs.append(-episode.episode_return)
    assert costs[0] == pytest.approx(costs[1], rel=1e-4)
