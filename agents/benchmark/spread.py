"""How far a replayed evaluation can move on another machine: 1-ulp start perturbations.

A closed loop of a chaotic plant amplifies any last-bit difference (another CPU's BLAS or MKL
kernel, another library build) until the episode is a different one; its cost then differs by
far more than rounding. :func:`measure_spread` replays an evaluation with the initial state
moved by one unit in the last place (``np.nextafter``) in one component at a time, which is the
smallest difference another machine could make, and reports how far the mean cost moves and
after how many steps the trajectories part (:func:`divergence_step`).

The perturbation acts on the drawn start state itself, before the environment computes its
first observation (:class:`PerturbedStart`): with ``ulps=0`` the episode is bit for bit the
unperturbed one, so any difference is the perturbation's doing.

The evaluations measured are those of the shipped agents (the evaluation recorded at the end of
training: :func:`agent_evaluation`) and the benchmark's episodes (:func:`benchmark_evaluation`,
built with :mod:`agents.benchmark`). ``scripts/replay_spread.py`` writes the report.
"""

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np

from agents import benchmark as bench
from agents.training import make_env
from controllers.evaluation import Episode, rollout

__all__ = [
    "CHAOTIC_THRESHOLD",
    "DIVERGENCE_RTOL",
    "Evaluation",
    "Perturbation",
    "PerturbedAction",
    "PerturbedStart",
    "Spread",
    "SpreadItem",
    "agent_evaluation",
    "benchmark_evaluation",
    "divergence_step",
    "evaluation_of",
    "measure_spread",
    "perturbations",
    "recorded_cost",
    "shift_ulps",
    "sizes",
]

DIVERGENCE_RTOL = 1e-9
"""Relative state difference at which a perturbed trajectory counts as parted."""
CHAOTIC_THRESHOLD = 0.01
"""A figure is flagged chaotic when its perturbed means span more than this, relative."""
_START_HOOKS = ("_reset_plant", "_start")
"""The environments' methods that receive the drawn start state: the tether tasks'
``_reset_plant(x0)``, the F-15's ``_start(x)``."""


def shift_ulps(x: np.ndarray, component: int, ulps: int) -> np.ndarray:
    """A copy of ``x`` with ``x[component]`` moved by ``ulps`` units in the last place
    (``np.nextafter`` applied ``abs(ulps)`` times, towards +inf for ``ulps > 0``). A zero
    component moves by ``ulps`` ulps of the largest component instead: an ulp of 0 is a
    denormal that no computation notices."""
    y = np.array(x, dtype=np.float64, copy=True)
    if ulps and y[component] == 0.0:
        y[component] = ulps * np.spacing(np.max(np.abs(y)))
        return y
    direction = math.inf if ulps > 0 else -math.inf
    for _ in range(abs(int(ulps))):
        y[component] = np.nextafter(y[component], direction)
    return y


@dataclass(frozen=True)
class Perturbation:
    """Move one number of an episode by ``ulps`` units in the last place (0: none).

    ``target="state"``: start-state component ``component``, in float64 (the plant's
    precision). ``target="action"``: component ``component`` of the policy's first action,
    in the action's own precision (float32 for the RL agents: what a different matrix-product
    kernel changes first).
    """

    target: str = "state"
    component: int = 0
    ulps: int = 0

    def __post_init__(self):
        if self.target not in ("state", "action"):
            raise ValueError(f"target must be 'state' or 'action', got {self.target!r}")

    def label(self) -> str:
        return f"{'x0' if self.target == 'state' else 'a0'}[{self.component}]{self.ulps:+d} ulp"


def perturbations(count: int, n_state: int, n_action: int = 1) -> list[Perturbation]:
    """``count`` one-ulp perturbations, alternating between the start state (components 0, 1,
    ... of ``n_state``) and the first action (components of ``n_action``), +1 ulp on the first
    pass over the components, -1 ulp on the second, and so on."""
    result = []
    for i in range(count):
        size, target = (n_state, "state") if i % 2 == 0 else (n_action, "action")
        k = i // 2
        result.append(Perturbation(target, k % size, 1 if (k // size) % 2 == 0 else -1))
    return result


class PerturbedAction:
    """A policy whose first action of every episode is moved by ``ulps`` units in the last
    place of its dtype in component ``component``; every other call is the wrapped policy's.

    Parameters
    ----------
    policy
        Anything with SB3's ``predict`` (``episode_start`` marks an episode's first call).
    component, ulps : int
        The shifted component of the action and the shift (0: the wrapped policy exactly).
    """

    def __init__(self, policy, component: int = 0, ulps: int = 0):
        self.policy, self.component, self.ulps = policy, int(component), int(ulps)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        action, state = self.policy.predict(
            observation, state=state, episode_start=episode_start, deterministic=deterministic
        )
        if self.ulps and episode_start is not None and np.all(episode_start):
            action = np.array(action, copy=True)
            flat = action.reshape(-1)
            direction = np.array(math.inf if self.ulps > 0 else -math.inf, dtype=action.dtype)
            for _ in range(abs(self.ulps)):
                flat[self.component] = np.nextafter(flat[self.component], direction)
        return action, state


class PerturbedStart(gym.Wrapper):
    """Shift the drawn start state of every episode by a :class:`Perturbation`.

    The shift is applied where the environment receives its start (its ``_reset_plant`` or
    ``_start`` method, see :data:`_START_HOOKS`), so the first observation, the sensors and the
    plant all see the shifted state and every random stream is untouched. A perturbation of
    the action (``target="action"``) is :class:`PerturbedAction`'s: this wrapper then does
    nothing.

    Parameters
    ----------
    env : gym.Env
        A tether or F-15 environment (any wrappers).
    perturbation : Perturbation
        The shift; ``ulps=0`` leaves the episode bit for bit unchanged.
    """

    def __init__(self, env: gym.Env, perturbation: Perturbation):
        super().__init__(env)
        self.perturbation = perturbation
        task = env.unwrapped
        self._hook = next((name for name in _START_HOOKS if hasattr(task, name)), None)
        if self._hook is None:
            raise TypeError(f"{type(task).__name__} has none of the start hooks {_START_HOOKS}")

    def reset(self, **kwargs):
        task = self.env.unwrapped
        original = getattr(task, self._hook)
        p = self.perturbation
        if p.target != "state":
            return self.env.reset(**kwargs)

        def shifted(x, *args, **hook_kwargs):
            return original(shift_ulps(x, p.component, p.ulps), *args, **hook_kwargs)

        # An instance attribute shadows the method for this reset only.
        setattr(task, self._hook, shifted)
        try:
            return self.env.reset(**kwargs)
        finally:
            delattr(task, self._hook)


def divergence_step(a: Episode, b: Episode, rtol: float = DIVERGENCE_RTOL) -> int | None:
    """First step at which the true states of two episodes differ by more than ``rtol``
    relative (max-norm, relative to the max-norm of ``a``'s state; 0 is the reset), or None if
    they never do over their common length (a different length counts as parted there)."""
    sa, sb = a.info_array("state"), b.info_array("state")
    n = min(len(sa), len(sb))
    scale = np.maximum(np.max(np.abs(sa[:n]), axis=1), np.finfo(float).tiny)
    difference = np.max(np.abs(sa[:n] - sb[:n]), axis=1)
    # NaN states (a diverged plant) compare as parted unless both are NaN.
    parted = (difference > rtol * scale) | (np.isnan(difference) & ~np.isnan(sa[:n]).all(axis=1))
    hits = np.flatnonzero(parted)
    if hits.size:
        return int(hits[0])
    return None if len(sa) == len(sb) else n


@dataclass
class Evaluation:
    """An evaluation to replay: ``make_env()`` and ``make_policy(env)`` build one episode's
    environment and policy, played on each of ``seeds``; ``recorded`` is the mean cost
    published for it (NaN if none)."""

    policy: str
    env_id: str
    scenario: str
    make_env: Callable[[], gym.Env]
    make_policy: Callable[[gym.Env], object]
    seeds: Sequence[int]
    recorded: float = math.nan


@dataclass
class Spread:
    """The replays of one :class:`Evaluation`.

    ``costs[j][i]``: cost of seed ``i`` under perturbation ``j`` (``perturbations[0]`` is the
    unperturbed replay); ``divergence[j][i]``: :func:`divergence_step` of that episode from the
    unperturbed one (None: never parted); ``steps[i]``: length of the unperturbed episode.
    """

    evaluation: Evaluation
    perturbations: list[Perturbation]
    costs: np.ndarray
    divergence: list[list[int | None]]
    steps: list[int]
    episodes: list[Episode] = field(default_factory=list, repr=False)

    @property
    def replayed(self) -> float:
        return float(np.mean(self.costs[0]))

    @property
    def perturbed_means(self) -> np.ndarray:
        return np.mean(self.costs[1:], axis=1)

    @property
    def means(self) -> np.ndarray:
        """The unperturbed and every perturbed mean."""
        return np.mean(self.costs, axis=1)

    @property
    def relative_range(self) -> float:
        """(max - min) of :attr:`means` relative to the unperturbed mean."""
        return float(np.ptp(self.means) / abs(self.replayed))

    @property
    def max_episode_relative_difference(self) -> float:
        """Largest abs(perturbed - unperturbed) / abs(unperturbed) over episodes."""
        return float(np.max(np.abs(self.costs[1:] - self.costs[0]) / np.abs(self.costs[0])))

    @property
    def first_divergence(self) -> int | None:
        """Earliest step at which any perturbed episode parted from its unperturbed one."""
        steps = [d for row in self.divergence[1:] for d in row if d is not None]
        return min(steps) if steps else None

    @property
    def chaotic(self) -> bool:
        return self.relative_range > CHAOTIC_THRESHOLD

    def row(self) -> dict:
        """The report's figures as a flat dict."""
        e = self.evaluation
        means = self.perturbed_means
        return {
            "policy": e.policy,
            "env_id": e.env_id,
            "scenario": e.scenario,
            "seeds": len(e.seeds),
            "perturbations": len(self.perturbations) - 1,
            "recorded": e.recorded,
            "replayed": self.replayed,
            "perturbed_min": float(means.min()),
            "perturbed_max": float(means.max()),
            "perturbed_std": float(means.std(ddof=1)) if len(means) > 1 else math.nan,
            "relative_range": self.relative_range,
            "max_episode_relative_difference": self.max_episode_relative_difference,
            "first_divergence_step": self.first_divergence,
            "min_episode_steps": min(self.steps),
            "chaotic": self.chaotic,
        }


def measure_spread(
    evaluation: Evaluation,
    shifts: Sequence[Perturbation],
    *,
    keep_episodes: bool = False,
) -> Spread:
    """Replay ``evaluation`` unperturbed and under each of ``shifts`` (one fresh environment
    and policy per episode, as the benchmark's workers do)."""
    plan = [Perturbation(), *shifts]
    costs = np.empty((len(plan), len(evaluation.seeds)))
    divergence: list[list[int | None]] = [[] for _ in plan]
    kept, steps = [], []
    for i, seed in enumerate(evaluation.seeds):
        reference = None
        for j, perturbation in enumerate(plan):
            env = PerturbedStart(evaluation.make_env(), perturbation)
            policy = evaluation.make_policy(env)
            if perturbation.target == "action":
                policy = PerturbedAction(policy, perturbation.component, perturbation.ulps)
            episode = rollout(env, policy, seed=int(seed))
            env.close()
            costs[j, i] = -episode.episode_return
            if j == 0:
                reference = episode
                steps.append(len(episode.rewards))
            divergence[j].append(divergence_step(reference, episode))
            if keep_episodes:
                kept.append(episode)
    return Spread(evaluation, plan, costs, divergence, steps, kept)


# ---- what is replayed --------------------------------------------------------------------------
def recorded_cost(run: str | Path) -> float:
    """The mean evaluation cost a shipped run recorded for its agent
    (:func:`agents.policy.recorded_evaluation`)."""
    from agents.policy import recorded_evaluation

    return recorded_evaluation(run)[1]


def agent_evaluation(run: str | Path, seeds: Sequence[int] | None = None) -> Evaluation:
    """The final evaluation of a shipped run, as :func:`agents.training.train` played it: the
    run's environment and its environment-side wrappers, the metadata's evaluation seeds
    (or the first of them: ``seeds``)."""
    from agents.training import load_agent

    # A shipped run may be named relative to the package's pretrained directory.
    run = Path(run) if (Path(run) / "metadata.json").exists() else bench.PRETRAINED_DIR / run
    metadata = json.loads((run / "metadata.json").read_text())
    config = metadata["config"]

    def build_env() -> gym.Env:
        return make_env(metadata["env_id"], config["env_kwargs"], metadata["environment_wrappers"])

    agent = load_agent(run)
    try:
        name = str(run.relative_to(bench.PRETRAINED_DIR))
    except ValueError:
        name = str(run)
    return Evaluation(
        policy=name,
        env_id=metadata["env_id"],
        scenario="training evaluation",
        make_env=build_env,
        # The agent is stateless across episodes (its step counter restarts at episode_start).
        make_policy=lambda env: agent,
        seeds=list(metadata["eval_seeds"] if seeds is None else seeds),
        recorded=recorded_cost(run),
    )


def benchmark_evaluation(
    env_id: str, scenario: str, spec: bench.PolicySpec, seeds: Sequence[int]
) -> Evaluation:
    """A benchmark row's episodes: :func:`agents.benchmark.make_env` and
    :func:`agents.benchmark.build_policy` for ``spec`` on ``scenario``, on ``seeds`` (the first
    only for a deterministic scenario, as the benchmark plays it)."""
    chosen = bench.scenarios(env_id)[scenario]
    seeds = list(seeds)[:1] if chosen.deterministic else list(seeds)
    task = bench.EpisodeTask(env_id, chosen, spec, int(seeds[0]))
    label = spec.name if spec.train_seed is None else f"{spec.name} seed {spec.train_seed}"
    return Evaluation(
        policy=label,
        env_id=env_id,
        scenario=scenario,
        make_env=lambda: bench.make_env(task),
        make_policy=lambda env: bench.build_policy(spec, env),
        seeds=seeds,
    )


# ---- plain-data plans (for worker processes) and the report ------------------------------------
@dataclass
class SpreadItem:
    """One evaluation to measure, as plain data (picklable, for
    :func:`agents.benchmark.parallel_map`): ``run`` (a shipped run's final evaluation) or
    ``env_id``, ``scenario`` and ``spec`` (a benchmark row); ``seeds`` (None: the run's
    evaluation seeds); ``count`` one-ulp perturbations (:func:`perturbations`)."""

    count: int
    seeds: Sequence[int] | None = None
    run: str | None = None
    env_id: str | None = None
    scenario: str | None = None
    spec: bench.PolicySpec | None = None


def evaluation_of(item: SpreadItem) -> Evaluation:
    if item.run is not None:
        return agent_evaluation(item.run, item.seeds)
    return benchmark_evaluation(item.env_id, item.scenario, item.spec, item.seeds)


def sizes(evaluation: Evaluation) -> tuple[int, int]:
    """(state size, action size) of the evaluation's environment."""
    env = evaluation.make_env()
    _, info = env.reset(seed=int(evaluation.seeds[0]))
    sizes = len(info["state"]), int(np.prod(env.action_space.shape))
    env.close()
    return sizes
