"""The batched F-15 environment: many aircraft stepped by one call of the plant kernel.

:class:`F15FaultVectorEnv` shares every step function with :class:`F15FaultEnv`
(:mod:`tether_env.envs.f15_fault`), so sub-environment i equals the single environment seeded
``seed + i`` bit for bit; this module adds the batching of the infos and the autoreset.
"""

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv

from tether_env.envs.f15_fault import (  # the step functions both environments share
    _PHYSICS_DT,
    _PRIVILEGED,
    F15FaultEnv,
    _checked_actions,
    _finish,
    _to_command,
)
from tether_env.envs.validation import ResetNeeded, positive_integer
from tether_env.physics.f15 import SURFACE_NAMES
from tether_env.sensors import SensorBank

__all__ = ["F15FaultVectorEnv"]


def _object_array(values) -> np.ndarray:
    """A 1-D object array of ``values`` (tuples stay whole: one per entry)."""
    array = np.empty(len(values), dtype=object)
    array[:] = values
    return array


def _stack_infos(infos):
    """Batch per-environment infos of identical structure the way VectorEnv does: arrays of
    the leaves (object arrays for non-numeric ones) and a True ``_key`` mask beside each key."""
    batched = {}
    for key, value in infos[0].items():
        values = [info[key] for info in infos]
        if isinstance(value, dict):
            batched[key] = _stack_infos(values)
        elif isinstance(value, np.ndarray | int | float | bool | np.number):
            batched[key] = np.array(values)
        else:
            batched[key] = _object_array(values)
        batched[f"_{key}"] = np.ones(len(infos), dtype=bool)
    return batched


def _with_masks(leaves: dict, n: int) -> dict:
    """``leaves`` (nested) with a True ``_key`` mask of n entries after each key."""
    batched = {}
    for key, value in leaves.items():
        batched[key] = _with_masks(value, n) if isinstance(value, dict) else value
        batched[f"_{key}"] = np.ones(n, dtype=bool)
    return batched


def _batched_info_leaves(envs, x, parts) -> dict:
    """What :func:`_stack_infos` makes of the infos of environments that just stepped (before
    the masks), built from the batch: their :meth:`_Episode.info` stacked."""
    commands, reasons, step_cost, fresh, valid = parts
    episodes = [env._episode for env in envs]
    p = np.array([episode.p for episode in episodes])
    # p holds k, then b, then the wing damage: the numbers the per-environment dicts hold.
    n = len(SURFACE_NAMES)
    return {
        "time": np.array([env.t for env in envs]),
        "state": x.copy(),
        "privileged": _object_array([_PRIVILEGED] * len(envs)),
        "fault_parameters": p.copy(),
        "fault": {
            "k": {name: p[:, j].copy() for j, name in enumerate(SURFACE_NAMES)},
            "b": {name: p[:, n + j].copy() for j, name in enumerate(SURFACE_NAMES)},
            "wing_damage": _object_array([e.fault_state.wing_damage for e in episodes]),
            "faults": _object_array([tuple([d.copy() for d in e._described]) for e in episodes]),
        },
        "command": commands,
        "sensor_fresh": fresh,
        "sensor_valid": valid,
        "termination_reason": _object_array([reason or None for reason in reasons]),
        "step_cost": step_cost,
    }


def _put_rows(leaves: dict, rows, infos) -> None:
    """Write the per-environment ``infos`` into the rows ``rows`` of the batched ``leaves``."""
    for key, value in leaves.items():
        if isinstance(value, dict):
            _put_rows(value, rows, [info[key] for info in infos])
        else:
            for row, info in zip(rows, infos, strict=True):
                value[row] = info[key]


def _expanded(leaves: dict, rows, size: int) -> dict:
    """Batched ``leaves`` of the environments ``rows`` spread over ``size`` rows (the others
    left to :func:`_put_rows`)."""
    out = {}
    for key, value in leaves.items():
        if isinstance(value, dict):
            out[key] = _expanded(value, rows, size)
        else:
            out[key] = np.empty((size,) + value.shape[1:], dtype=value.dtype)
            out[key][rows] = value
    return out


class F15FaultVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`F15FaultEnv` with the plant integrated as one batch.

    Sub-environment i behaves exactly like ``F15FaultEnv`` reset with seed ``seed + i``
    (faults and sensors stay per environment; the RK4 integration, the sensors, the reward and
    the infos are computed for all rows at once). Autoreset follows Gymnasium's default
    next-step mode: the step after an episode ends resets that environment and returns its
    first observation with zero reward. Errors as :class:`F15FaultEnv`; ``step`` before
    ``reset`` raises :class:`ResetNeeded`.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, **kwargs):
        if kwargs.get("render_mode") is not None:
            raise ValueError("the batched F-15 environment does not render")
        kwargs.pop("render_mode", None)
        self.num_envs = positive_integer(num_envs, "num_envs")
        first = F15FaultEnv(**kwargs)
        self.envs = [first] + [
            F15FaultEnv(plant=first.plant, **kwargs) for _ in range(num_envs - 1)
        ]
        self.plant = first.plant
        bank = SensorBank(first._bank.sensors, num_envs)
        for i, env in enumerate(self.envs):
            env._bank, env._bank_index = bank, i
        self.single_action_space = first.action_space
        self.single_observation_space = first.observation_space
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)
        self.observation_space = gym.vector.utils.batch_space(
            self.single_observation_space, num_envs
        )
        self._needs_reset = np.zeros(num_envs, dtype=bool)

    def reset(self, *, seed=None, options=None):
        if seed is None or isinstance(seed, int | np.integer):
            seeds = [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
        observations, infos = [], []
        for env, s in zip(self.envs, seeds, strict=True):
            obs, info = env.reset(seed=s, options=options)
            observations.append(obs)
            infos.append(info)
        self._needs_reset[:] = False
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(seeds[0])
        return np.stack(observations), _stack_infos(infos)

    def step(self, actions):
        envs = self.envs
        if any(env.x is None for env in envs):
            raise ResetNeeded("call reset() before step()")
        actions = _checked_actions(actions, (self.num_envs, 4))
        actions = np.clip(actions, -1.0, 1.0)
        live = ~self._needs_reset
        rows = np.flatnonzero(live)
        if len(rows) == self.num_envs:
            observations, rewards, terminated, truncated, infos = self._step_rows(envs, actions)
            self._needs_reset = terminated | truncated
            return observations, rewards, terminated, truncated, infos
        observations = np.zeros((self.num_envs,) + self.single_observation_space.shape)
        rewards = np.zeros(self.num_envs)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        stepped = None
        if len(rows):
            obs, rew, term, trunc, stepped = self._step_rows([envs[i] for i in rows], actions[rows])
            observations[rows], rewards[rows], terminated[rows], truncated[rows] = (
                obs,
                rew,
                term,
                trunc,
            )
        resets = np.flatnonzero(~live)
        reset_infos = []
        for i in resets:
            observations[i], info = envs[i].reset(options=None)
            reset_infos.append(info)
        if stepped is None:
            infos = _stack_infos(reset_infos)
        else:
            leaves = _expanded(_strip_masks(stepped), rows, self.num_envs)
            _put_rows(leaves, resets, reset_infos)
            infos = _with_masks(leaves, self.num_envs)
        self._needs_reset = terminated | truncated
        return observations, rewards, terminated, truncated, infos

    def _step_rows(self, envs, actions):
        """Step the sub-environments ``envs`` (all live) with their clipped actions."""
        first = envs[0]
        u = _to_command(actions, first._step_constants.command_scales)
        x = np.array([env.x for env in envs])
        p = np.array([env._episode.p for env in envs])
        x, y = self.plant.advance(x, u, p, _PHYSICS_DT, round(first.dt / _PHYSICS_DT))
        for env, x_next in zip(envs, x, strict=True):
            env.x = x_next
            env.steps += 1
            env.t = env.steps * env.dt
        obs, rewards, terminated, truncated, parts = _finish(envs, x, y, actions)
        infos = _with_masks(_batched_info_leaves(envs, x, parts), len(envs))
        return obs, rewards, terminated, truncated, infos


def _strip_masks(batched: dict) -> dict:
    """:func:`_with_masks` undone."""
    return {
        key: _strip_masks(value) if isinstance(value, dict) else value
        for key, value in batched.items()
        if not key.startswith("_")
    }
