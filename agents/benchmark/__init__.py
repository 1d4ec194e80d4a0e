"""Head-to-head benchmark: model-based policies against RL agents on the same episodes.

One episode is an :class:`EpisodeTask`: (environment id, :class:`Scenario`, :class:`PolicySpec`,
evaluation seed). Every piece of it is plain data, so a task can be shipped to a worker process
or a Ray task; the worker builds the environment and the policy from it, plays the episode with
:func:`controllers.evaluation.rollout` and returns a flat record of metrics (see
:func:`run_episode`). Everything random is seeded from the task, so the records do not depend on
which backend ran them (only the timing fields, :data:`TIMING_FIELDS`, do).

:func:`summarise` aggregates the records across seeds (bootstrap 95 % confidence intervals with
a fixed bootstrap seed; for RL the interquartile mean across training seeds) into one JSON
layout; :func:`markdown_table`, :func:`write_csv` and the ``plot_*`` functions write
the reports.

:func:`parallel_map` runs the episodes (:func:`run_tasks`) or RL training runs
(:func:`train_runs`, e.g. an algorithm's training seeds) on a local process pool or on Ray.

Environments plug in through :class:`EnvFamily` (scenarios, the environment each kind runs
on, policy builders, filter, task metrics, trajectory plot, oracle): the two tether
environments and the F-15 are registered here; another plant registers its own with
:func:`register_env_family`.

Policy kinds: ``"rhc"`` (receding horizon on the full state), ``"rhc+filter"`` (the same behind
the square-root UKF on the measured environment), ``"baseline"`` (a stabilising feedback law),
``"rl"`` (an SB3 agent loaded with :func:`agents.policy.load_agent`) and ``"rl+filter"`` (the
agent behind the filter on the measured environment). On the tether the full state is the
environment's observation and the measured environment is ``observation="measurement"``; on the
F-15 the full state is the true state and fault (:class:`~controllers.f15.
PrivilegedObservation`, the layout of the filter's estimate), the measured environment is the
sensor one, and the baseline, the fault-unaware LQR, also runs behind the filter.


Modules: :mod:`~agents.benchmark.spec` (plain data), :mod:`~agents.benchmark.registry` (environment
families), :mod:`~agents.benchmark.families` (the tether and F-15 families),
:mod:`~agents.benchmark.runner` (one episode), :mod:`~agents.benchmark.parallel` (backends),
:mod:`~agents.benchmark.stats`, :mod:`~agents.benchmark.report` and :mod:`~agents.benchmark.plots`.
Everything public is importable from ``agents.benchmark``.
"""

import agents.benchmark.families  # noqa: F401  (registers the tether and F-15 families)
from agents.benchmark.parallel import (
    RAY_INSTALL_HINT,
    TrainingJob,
    parallel_map,
    run_tasks,
    run_training_job,
    train_runs,
)
from agents.benchmark.plots import plot_costs, plot_learning_curves, plot_trajectories
from agents.benchmark.registry import (
    ENV_FAMILIES,
    EnvFamily,
    family_of,
    register_env_family,
    scenarios,
)
from agents.benchmark.report import (
    headline_table,
    markdown_table,
    summary_rows,
    task_as_dict,
    to_json,
    write_csv,
)
from agents.benchmark.runner import (
    build_policy,
    deterministic_part,
    discover_agents,
    episode_tasks,
    filter_available,
    make_env,
    run_episode,
    with_filter,
)
from agents.benchmark.spec import (
    FILTER_KINDS,
    KINDS,
    RL_KINDS,
    TIMING_FIELDS,
    EpisodeTask,
    PolicySpec,
)
from agents.benchmark.stats import BOOTSTRAP_SEED, N_BOOTSTRAP, interquartile_mean, summarise
from agents.policy import PRETRAINED_DIR
from tether_env.scenarios import F15_ID, FLEXIBLE_ID, RIGID_ID, Scenario, f15_scenario

__all__ = [
    "BOOTSTRAP_SEED",
    "ENV_FAMILIES",
    "F15_ID",
    "FILTER_KINDS",
    "FLEXIBLE_ID",
    "KINDS",
    "N_BOOTSTRAP",
    "PRETRAINED_DIR",
    "RAY_INSTALL_HINT",
    "RIGID_ID",
    "RL_KINDS",
    "TIMING_FIELDS",
    "EnvFamily",
    "EpisodeTask",
    "PolicySpec",
    "Scenario",
    "TrainingJob",
    "build_policy",
    "deterministic_part",
    "discover_agents",
    "episode_tasks",
    "f15_scenario",
    "headline_table",
    "family_of",
    "filter_available",
    "interquartile_mean",
    "make_env",
    "markdown_table",
    "parallel_map",
    "plot_costs",
    "plot_learning_curves",
    "plot_trajectories",
    "register_env_family",
    "run_episode",
    "run_tasks",
    "run_training_job",
    "scenarios",
    "summarise",
    "summary_rows",
    "task_as_dict",
    "to_json",
    "train_runs",
    "with_filter",
    "write_csv",
]
