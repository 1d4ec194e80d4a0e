"""The diagnostics protocol and the latency summary shared by the benchmark and the scripts."""

import gymnasium as gym
import numpy as np
import pytest

import tether_env  # noqa: F401
from controllers.evaluation import Diagnostics, latency_summary, policy_diagnostics, rollout
from controllers.in_the_loop import FilterInTheLoop
from controllers.rhc import PersistentFallbackWarning
from controllers.tether import FeedbackLinearisedRetrieval, tether_filter_factory, tether_rhc


def test_latency_summary_is_median_p95_and_max():
    ms = np.arange(1.0, 101.0)
    assert latency_summary(ms) == {"median": 50.5, "p95": 95.05, "max": 100.0}


def test_a_policy_without_diagnostics_reports_zeros():
    env = gym.make("tether_env/RigidTetherRetrieval-v0", episode_time=0.05)
    assert policy_diagnostics(FeedbackLinearisedRetrieval(env)) == Diagnostics(0, 0)


def test_filter_in_the_loop_adds_its_fallbacks_to_the_wrapped_policys():
    env = gym.make(
        "tether_env/RigidTetherRetrieval-v0", episode_time=0.2, observation="measurement"
    )
    rhc = tether_rhc(env, max_iter=1)  # one Newton step: most decisions fail and fall back
    policy = FilterInTheLoop(rhc, tether_filter_factory(env))
    with pytest.warns(PersistentFallbackWarning):
        rollout(env, policy, seed=0)
    failures = sum(log.failures for log in rhc.logs)
    fallbacks = sum(log.fallbacks for log in rhc.logs)
    assert failures > 0
    assert rhc.diagnostics() == Diagnostics(failures, fallbacks)
    assert policy_diagnostics(policy) == Diagnostics(failures, fallbacks + policy.stats.fallbacks)
