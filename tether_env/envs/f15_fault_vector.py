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
    _PRIVILEGED,
    PHYSICS_DT,
    TERMINATION_REASONS,
    F15FaultEnv,
    _checked_actions,
    _judge,
    _observe_rows,
    _to_command,
)
from tether_env.envs.validation import ResetNeeded, positive_integer, reset_mask
from tether_env.physics.f15 import PARAMETER_NAMES, STATE_NAMES, SURFACE_NAMES
from tether_env.sensors import SensorBank

__all__ = ["F15FaultVectorEnv"]


def _object_array(values) -> np.ndarray:
    """A 1-D object array of ``values`` (tuples stay whole: one per entry)."""
    array = np.empty(len(values), dtype=object)
    array[:] = values
    return array


# info["termination_reason"] of each termination code: what F15FaultEnv reports.
_REASON_INFO = _object_array([reason or None for reason in TERMINATION_REASONS])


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


def _mask_count(leaves: dict) -> int:
    """How many keys ``leaves`` holds, nested ones included."""
    return sum(1 + (_mask_count(v) if isinstance(v, dict) else 0) for v in leaves.values())


def _with_masks(leaves: dict, n: int, count: int | None = None) -> dict:
    """``leaves`` (nested) with a True ``_key`` mask of n entries after each key.

    Parameters
    ----------
    leaves : dict
        Batched info leaves (nested dicts of arrays of n rows).
    n : int
        Entries of each mask.
    count : int, optional
        :func:`_mask_count` of ``leaves``, when the caller knows it.
    """
    # One allocation for all the masks (an np.ones per mask costs as much as the rest of the
    # infos); each mask is a row of a block made for this call, so the caller may keep or edit
    # them.
    masks = np.ones((_mask_count(leaves) if count is None else count, n), dtype=bool)
    return _interleave_masks(leaves, iter(masks))


def _interleave_masks(leaves: dict, masks) -> dict:
    """``leaves`` with the next of the iterator ``masks`` after each key, depth first."""
    batched = {}
    for key, value in leaves.items():
        batched[key] = _interleave_masks(value, masks) if isinstance(value, dict) else value
        batched[f"_{key}"] = next(masks)
    return batched


def _put_rows(leaves: dict, rows, infos) -> None:
    """Write the per-environment ``infos`` into the rows ``rows`` of the batched ``leaves``."""
    for key, value in leaves.items():
        if isinstance(value, dict):
            _put_rows(value, rows, [info[key] for info in infos])
        else:
            for row, info in zip(rows, infos, strict=True):
                value[row] = info[key]


def _spread(batched: dict, rows, size: int) -> dict:
    """Infos batched over the environments ``rows`` (with their ``_key`` masks) as infos of
    ``size`` environments: the others' entries empty and masked out, as Gymnasium's vector
    environments report a partial reset."""
    out = {}
    for key, value in batched.items():
        if isinstance(value, dict):
            out[key] = _spread(value, rows, size)
        elif key.startswith("_") and key[1:] in batched:
            out[key] = np.zeros(size, dtype=bool)
            out[key][rows] = True
        else:
            out[key] = np.zeros((size,) + value.shape[1:], dtype=value.dtype)
            out[key][rows] = value
    return out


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
    first observation with zero reward. ``reset(options={"reset_mask": mask})`` restarts only
    the sub-environments where the bool array ``mask`` is True (Gymnasium's partial reset,
    seeded ``seed + i`` as a full reset would seed them), cancelling their pending autoreset;
    the others keep their episodes and report their last observation, their infos masked out.
    Errors as :class:`F15FaultEnv`; ``step`` before ``reset`` raises :class:`ResetNeeded`.

    The batch owns the plant states and fault parameters as (num_envs, 19) and (num_envs, 10)
    arrays: each sub-environment's ``x`` is a view of its row, its ``t`` and ``steps`` are
    written back at every step, and what the infos need of its faults (which change only at an
    onset or a clearance) is copied into the batch when they change.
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
        self._substeps = first.physics_substeps
        self._all_rows = np.arange(num_envs)
        self._x = np.zeros((num_envs, len(STATE_NAMES)))
        self._p = np.zeros((num_envs, len(PARAMETER_NAMES)))
        self._steps = np.zeros(num_envs, dtype=np.int64)
        # Per row: when its fault state and its faults' description next change, whether it
        # has sensor faults, its wing damage and description (for the infos).
        self._next_event = np.zeros(num_envs)
        self._next_change = np.zeros(num_envs)
        self._corrupts = np.zeros(num_envs, dtype=bool)
        self._wing_damage = np.empty(num_envs, dtype=object)
        self._described = [()] * num_envs
        self._privileged = _object_array([_PRIVILEGED] * num_envs)
        self._has_state = np.zeros(num_envs, dtype=bool)
        self._ready = False  # every row has a state: step may run
        self._mask_count = None

    def reset(self, *, seed=None, options=None):
        options = dict(options) if isinstance(options, dict) else options
        mask = reset_mask(
            options.pop("reset_mask", None) if isinstance(options, dict) else None, self.num_envs
        )
        if not (mask.all() or self._ready):
            raise ResetNeeded("reset every sub-environment (no reset_mask) before a partial reset")
        if seed is None or isinstance(seed, int | np.integer):
            seeds = [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
        rows = np.flatnonzero(mask)
        observations, infos = [], []
        try:
            for i in rows.tolist():
                obs, info = self.envs[i].reset(seed=seeds[i], options=options)
                self._adopt(i)
                observations.append(obs)
                infos.append(info)
        finally:  # a failed reset leaves the rows reset so far adopted, the others as they were
            self._ready = bool(self._has_state.all())
        self._needs_reset[mask] = False
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(seeds[0])
        if len(rows) == self.num_envs:
            self._observations = np.stack(observations)
            return self._observations, _stack_infos(infos)
        self._observations = self._observations.copy()  # the caller may hold the last ones
        self._observations[rows] = observations
        return self._observations, _spread(_stack_infos(infos), rows, self.num_envs)

    def step(self, actions):
        if not self._ready:
            raise ResetNeeded("call reset() before step()")
        actions = _checked_actions(actions, (self.num_envs, 4))
        actions = np.clip(actions, -1.0, 1.0)
        if not self._needs_reset.any():
            observations, rewards, terminated, truncated, leaves = self._step_rows(
                self._all_rows, actions, slice(None)
            )
            if self._mask_count is None:  # the infos' keys are the same at every step
                self._mask_count = _mask_count(leaves)
            infos = _with_masks(leaves, self.num_envs, self._mask_count)
            self._needs_reset = terminated | truncated
            self._observations = observations
            return observations, rewards, terminated, truncated, infos
        live = ~self._needs_reset
        rows = np.flatnonzero(live)
        observations = np.zeros((self.num_envs,) + self.single_observation_space.shape)
        rewards = np.zeros(self.num_envs)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        leaves = None
        if len(rows):
            obs, rew, term, trunc, leaves = self._step_rows(rows, actions[rows], rows)
            observations[rows], rewards[rows], terminated[rows], truncated[rows] = (
                obs,
                rew,
                term,
                trunc,
            )
        resets = np.flatnonzero(~live)
        reset_infos = []
        for i in resets.tolist():
            observations[i], info = self.envs[i].reset(options=None)
            self._adopt(i)
            reset_infos.append(info)
        if leaves is None:
            infos = _stack_infos(reset_infos)
        else:
            leaves = _expanded(leaves, rows, self.num_envs)
            _put_rows(leaves, resets, reset_infos)
            infos = _with_masks(leaves, self.num_envs)
        self._needs_reset = terminated | truncated
        self._observations = observations
        return observations, rewards, terminated, truncated, infos

    # ------------------------------------------------------------------ the batch's own state
    def _adopt(self, i: int) -> None:
        """Take sub-environment i's state, just reset, into the batch: its ``x`` becomes a
        view of row i."""
        env = self.envs[i]
        self._x[i] = env.x
        env.x = self._x[i]
        self._steps[i] = env.steps
        self._corrupts[i] = env._episode.corrupts_sensors
        self._adopt_faults(i)
        self._has_state[i] = True

    def _adopt_faults(self, i: int) -> None:
        """Copy what the batch keeps of sub-environment i's faults, just (re)computed."""
        episode = self.envs[i]._episode
        self._p[i] = episode.p
        self._next_event[i], self._next_change[i] = episode._next_event, episode._next_change
        self._wing_damage[i] = episode.fault_state.wing_damage
        self._described[i] = episode._described

    def _update_faults(self, rows, select, x, times) -> None:
        """Bring the fault states of the batch rows ``rows`` (selected by ``select``, their
        plants at x) to ``times``: :func:`tether_env.envs.f15_fault._finish`'s test, made on
        the whole batch."""
        due = (times >= self._next_event[select] - 1e-12) | (
            times + 1e-12 >= self._next_change[select]
        )
        for k in np.flatnonzero(due).tolist():
            i = int(rows[k])
            self.envs[i]._episode.update_faults(float(times[k]), x[k])
            self._adopt_faults(i)

    # ------------------------------------------------------------------ one step of some rows
    def _step_rows(self, rows, actions, select):
        """Step the batch rows ``rows`` (all live) with their clipped actions: observations,
        rewards, terminations, truncations and the info leaves (without masks).

        Parameters
        ----------
        rows : ndarray of int
            The rows, ascending.
        actions : ndarray, shape (len(rows), 4)
        select : slice or ndarray of int
            What selects those rows from the batch's arrays: ``rows``, or ``slice(None)`` when
            they are all of them (views instead of copies).
        """
        envs, first = self.envs, self.envs[0]
        u = _to_command(actions, first._step_constants.command_scales)
        x, y = self.plant.advance(self._x[select], u, self._p[select], PHYSICS_DT, self._substeps)
        self._x[select] = x
        steps = self._steps[select] + 1
        self._steps[select] = steps
        times = steps * first.dt  # as F15FaultEnv's t = steps * dt, bit for bit
        for i, s, t in zip(rows.tolist(), steps.tolist(), times.tolist(), strict=True):
            env = envs[i]
            env.steps, env.t = s, t
        commands, step_cost, rewards, terminated, truncated, codes = _judge(
            first, x, y, actions, times
        )
        self._update_faults(rows, select, x, times)
        corrupting = [
            (k, envs[rows[k]]._episode) for k in np.flatnonzero(self._corrupts[select]).tolist()
        ]
        obs, fresh, valid = _observe_rows(first, x, y, times, rows, corrupting)
        parts = (commands, codes, step_cost, fresh, valid)
        leaves = self._info_leaves(rows, select, x, times, parts)
        return obs, rewards, terminated, truncated, leaves

    def _info_leaves(self, rows, select, x, times, parts) -> dict:
        """What :func:`_stack_infos` makes of the infos of the rows ``rows`` that just stepped
        (before the masks): their :meth:`_Episode.info` stacked, from the batch.

        Parameters
        ----------
        rows : ndarray of int
            The batch rows.
        select : slice or ndarray of int
            What selects them from the batch's arrays (see :meth:`_step_rows`).
        x : ndarray, shape (len(rows), 19)
            Their new states, an array of this step's own (kept in the infos, not copied).
        times : ndarray, shape (len(rows),)
        parts : tuple
            Commands, loss-of-control codes, step costs, sensor freshness and validity.
        """
        commands, codes, step_cost, fresh, valid = parts
        p = self._p[select].copy()  # after the fault updates, as the episodes' p
        # p holds k, then b, then the wing damage: the numbers the per-environment dicts hold.
        n = len(SURFACE_NAMES)
        described = self._described
        return {
            "time": times,
            "state": x,
            "privileged": self._privileged[select].copy(),
            "fault_parameters": p,
            "fault": {
                "k": {name: p[:, j].copy() for j, name in enumerate(SURFACE_NAMES)},
                "b": {name: p[:, n + j].copy() for j, name in enumerate(SURFACE_NAMES)},
                "wing_damage": self._wing_damage[select].copy(),
                # New dicts every step, as the single environment's: an info is the caller's.
                "faults": _object_array(
                    [tuple(map(dict.copy, described[i])) for i in rows.tolist()]
                ),
            },
            "command": commands,
            "sensor_fresh": fresh,
            "sensor_valid": valid,
            "termination_reason": _REASON_INFO[codes],
            "step_cost": step_cost,
        }
