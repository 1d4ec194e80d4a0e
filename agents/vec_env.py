"""A stable-baselines3 ``VecEnv`` over a Gymnasium vector environment, in one process.

The project's batched environments (``gym.make_vec("tether_env/RigidTetherRetrieval-v0",
num_envs=N, vectorization_mode="vector_entry_point")``, the F-15's ``F15FaultVectorEnv``) step
every sub-environment in one call; SB3's own ``DummyVecEnv`` and ``SubprocVecEnv`` step copies
of the single environment one by one or in worker processes. :class:`GymnasiumVecEnv` gives SB3
the batched environment directly::

    venv = VecMonitor(GymnasiumVecEnv(gym.make_vec(env_id, num_envs=64,
                                                   vectorization_mode="vector_entry_point")))
    PPO("MlpPolicy", venv).learn(...)

It follows SB3's ``VecEnv`` contract as ``DummyVecEnv`` implements it: on the step an episode
ends, ``dones[i]`` is True, the observation returned is the first one of the next episode,
``infos[i]["terminal_observation"]`` the last one of the episode that ended, and
``infos[i]["TimeLimit.truncated"]`` is ``truncated and not terminated`` (so SB3 bootstraps
from the terminal observation on a truncation, not on a termination); rewards are float32;
``infos`` is a list of one dict per sub-environment (from Gymnasium's dict of arrays, the
``"_key"`` masks honoured). Episode statistics (``info["episode"]``) come from SB3's
``VecMonitor`` on top.

Gymnasium's vector environments reset a finished sub-environment in one of three ways, declared
in ``metadata["autoreset_mode"]``; the adapter handles each:

``SAME_STEP``
    The vector environment resets on the same step and reports the episode's last observation
    and info as ``infos["final_obs"]`` and ``infos["final_info"]``.
``NEXT_STEP`` (Gymnasium's default, and the project's batched envs)
    The vector environment resets on the *next* step, ignoring that step's action. SB3 needs
    the new episode's observation now, so the adapter takes it now: when every sub-environment
    ended on this step, by taking that autoreset step at once (no sub-environment moves; the
    ``reset_infos`` are then the infos of that step);
    otherwise by resetting only the finished ones, ``reset(options={"reset_mask": dones})``
    (Gymnasium's partial reset, which also cancels their pending autoreset). A vector env that
    cannot reset a subset raises then, with a message saying so.
``DISABLED``
    The adapter resets the finished sub-environments with ``reset_mask``.

Seeding follows SB3: ``seed(s)`` makes the next ``reset()`` pass ``seed=s`` to the vector
environment, whose convention for a single integer is sub-environment i seeded ``s + i``
(``DummyVecEnv``'s: Gymnasium's ``SyncVectorEnv`` and ``F15FaultVectorEnv`` do so; the rigid
tether's batched env draws all its perturbed starts from one generator seeded ``s``, so its
perturbed starts differ from those of single envs seeded ``s + i``). ``set_options`` works if
every sub-environment gets the same options (a Gymnasium vector env takes one ``options``).
"""

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
    VecEnvWrapper,
)

__all__ = ["GymnasiumVecEnv", "RewardFloor", "unbatch_infos"]


def unbatch_infos(infos: dict, num_envs: int) -> list[dict]:
    """One dict per sub-environment from a Gymnasium vector env's dict of arrays.

    An entry ``key`` with a mask ``"_key"`` goes only to the sub-environments where the mask is
    True; nested dicts are split the same way; an array (or list) of length ``num_envs`` is
    split by row; anything else is given to every sub-environment.

    Parameters
    ----------
    infos : dict
        The ``info`` of a vector env's ``reset`` or ``step``.
    num_envs : int
        Its number of sub-environments.
    """
    keys, columns, masked = [], [], []
    for key, value in infos.items():
        if isinstance(key, str) and key.startswith("_") and key[1:] in infos:
            continue  # the mask of another entry
        if isinstance(value, dict):
            parts = unbatch_infos(value, num_envs)
        elif isinstance(value, np.ndarray) and value.shape[:1] == (num_envs,):
            parts = value.tolist() if value.ndim == 1 else list(value)
        elif isinstance(value, list | tuple) and len(value) == num_envs:
            parts = list(value)
        else:
            parts = [value] * num_envs
        mask = infos.get(f"_{key}") if isinstance(key, str) else None
        if mask is None:
            keys.append(key)
            columns.append(parts)
        else:
            masked.append((key, parts, mask))
    rows = [dict(zip(keys, values, strict=True)) for values in zip(*columns, strict=True)]
    if not columns:
        rows = [{} for _ in range(num_envs)]
    for key, parts, mask in masked:
        for i in np.flatnonzero(mask):
            rows[i][key] = parts[i]
    return rows


class GymnasiumVecEnv(VecEnv):
    """SB3's ``VecEnv`` over one Gymnasium ``VectorEnv`` (see the module docstring).

    Parameters
    ----------
    vector_env : gym.vector.VectorEnv
        The batched environment; ``metadata["autoreset_mode"]`` (default ``NEXT_STEP``) says
        how it restarts a finished sub-environment.

    Notes
    -----
    ``get_attr``, ``set_attr``, ``env_method`` and ``env_is_wrapped`` act on the
    sub-environments when the vector env keeps them as a list ``envs`` (Gymnasium's
    ``SyncVectorEnv``, the F-15's batched env); otherwise ``get_attr`` returns the vector env's
    attribute (common to its sub-environments) for each index, ``set_attr`` sets it on the
    vector env when addressed to every index, ``env_is_wrapped`` is False, and ``env_method``
    raises NotImplementedError: there is no single-environment method to call.
    """

    def __init__(self, vector_env: gym.vector.VectorEnv):
        self.vector_env = vector_env
        mode = vector_env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        self.autoreset_mode = AutoresetMode(mode)
        envs = getattr(vector_env, "envs", None)
        self._sub_envs = (
            list(envs) if isinstance(envs, Sequence) and len(envs) == vector_env.num_envs else None
        )
        super().__init__(
            vector_env.num_envs,
            vector_env.single_observation_space,
            vector_env.single_action_space,
        )
        self._actions: np.ndarray | None = None

    # ---- reset and step ---------------------------------------------------------------------
    def _reset_arguments(self) -> tuple[int | None, dict | None]:
        """The vector env's ``seed`` and ``options`` from SB3's per-sub-env ones."""
        seeds = list(self._seeds)
        seed = None
        if any(s is not None for s in seeds):
            seed = int(seeds[0])
            if seeds != [seed + i for i in range(self.num_envs)]:
                raise ValueError(
                    f"a vector env is seeded by one integer (sub-env i gets seed + i), got {seeds}"
                )
        options = self._options
        if any(o != options[0] for o in options):
            raise ValueError(
                "a Gymnasium vector env takes one options dict for every sub-environment, got "
                f"{options}"
            )
        return seed, (dict(options[0]) or None)

    def reset(self) -> VecEnvObs:
        seed, options = self._reset_arguments()
        observations, infos = self.vector_env.reset(seed=seed, options=options)
        self.reset_infos = unbatch_infos(infos, self.num_envs)
        self._reset_seeds()
        self._reset_options()
        return self._observations(observations)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        observations, rewards, terminated, truncated, infos = self.vector_env.step(self._actions)
        observations = self._observations(observations)
        terminated = np.asarray(terminated, dtype=bool)
        truncated = np.asarray(truncated, dtype=bool)
        dones = terminated | truncated
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            step_infos = self._same_step_infos(infos, dones)
            terminal = infos.get("final_obs")
        else:
            step_infos = unbatch_infos(infos, self.num_envs)
            terminal = observations.copy()
            if dones.any():
                observations = self._restart(observations, dones)
        for i in range(self.num_envs):
            step_infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            if dones[i]:
                step_infos[i]["terminal_observation"] = np.asarray(
                    terminal[i], dtype=self.observation_space.dtype
                )
        return observations, np.asarray(rewards, dtype=np.float32), dones, step_infos

    def _observations(self, observations) -> np.ndarray:
        return np.array(observations, dtype=self.observation_space.dtype)

    def _same_step_infos(self, infos: dict, dones: np.ndarray) -> list[dict]:
        """SAME_STEP: a finished sub-env's step info is its ``final_info``; the info the
        vector env reports for it is that of its reset."""
        rest = {k: v for k, v in infos.items() if k not in ("final_obs", "_final_obs")}
        rest.pop("final_info", None)
        rest.pop("_final_info", None)
        rows = unbatch_infos(rest, self.num_envs)
        final = unbatch_infos(infos.get("final_info", {}), self.num_envs)
        for i in np.flatnonzero(dones):
            self.reset_infos[i] = rows[i]
            rows[i] = final[i]
        return rows

    def _restart(self, observations: np.ndarray, dones: np.ndarray) -> np.ndarray:
        """NEXT_STEP and DISABLED: the first observations of the finished sub-envs' next
        episodes, now (their reset infos in ``reset_infos``)."""
        if self.autoreset_mode == AutoresetMode.NEXT_STEP and dones.all():
            # The autoreset step: every action is ignored and no sub-env moves.
            restarted, rewards, terminated, truncated, infos = self.vector_env.step(self._actions)
            if np.any(terminated) or np.any(truncated) or np.any(np.asarray(rewards) != 0):
                raise RuntimeError(
                    "the vector env declares NEXT_STEP autoreset but the step after every "
                    "sub-environment ended did not reset them"
                )
            self.reset_infos = unbatch_infos(infos, self.num_envs)
            return self._observations(restarted)
        try:
            restarted, infos = self.vector_env.reset(options={"reset_mask": dones.copy()})
        except (TypeError, ValueError) as error:
            raise NotImplementedError(
                f"{type(self.vector_env).__name__} autoresets on "
                f"{self.autoreset_mode.value} but cannot reset a subset of its sub-environments "
                "(reset(options={'reset_mask': mask})), which SB3 needs when some episodes end "
                f"before others: {error}"
            ) from error
        restarted = self._observations(restarted)
        observations[dones] = restarted[dones]
        rows = unbatch_infos(infos, self.num_envs)
        for i in np.flatnonzero(dones):
            self.reset_infos[i] = rows[i]
        return observations

    def close(self) -> None:
        self.vector_env.close()

    # ---- attributes and methods ---------------------------------------------------------------
    def get_images(self) -> Sequence[np.ndarray | None]:
        raise NotImplementedError(
            "GymnasiumVecEnv does not render (the project's batched environments do not)"
        )

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        indices = list(self._get_indices(indices))
        if self._sub_envs is not None:
            return [self._sub_envs[i].get_wrapper_attr(attr_name) for i in indices]
        value = getattr(self.vector_env, attr_name)
        return [value] * len(indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        indices = list(self._get_indices(indices))
        if self._sub_envs is not None:
            for i in indices:
                setattr(self._sub_envs[i], attr_name, value)
        elif sorted(indices) == list(range(self.num_envs)):
            setattr(self.vector_env, attr_name, value)
        else:
            raise NotImplementedError(
                f"{type(self.vector_env).__name__} has no separate sub-environments: an "
                f"attribute can only be set for all {self.num_envs} of them, got indices "
                f"{indices}"
            )

    def env_method(
        self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs
    ) -> list[Any]:
        if self._sub_envs is None:
            raise NotImplementedError(
                f"{type(self.vector_env).__name__} steps its sub-environments as one batch and "
                f"has no per-sub-environment {method_name!r} to call; use "
                "GymnasiumVecEnv.vector_env for the batched environment"
            )
        return [
            self._sub_envs[i].get_wrapper_attr(method_name)(*method_args, **method_kwargs)
            for i in self._get_indices(indices)
        ]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        from stable_baselines3.common.env_util import is_wrapped

        indices = list(self._get_indices(indices))
        if self._sub_envs is None:
            return [False] * len(indices)
        return [is_wrapped(self._sub_envs[i], wrapper_class) for i in indices]


class RewardFloor(VecEnvWrapper):
    """Training rewards raised to at least ``floor``: the learner's rewards only.

    The tasks charge a loss (the tether paid out, a tumble, the aircraft out of control) the
    failing state's cost rate for the time left, so a wild exploratory episode can cost 10^4 to
    10^5 in one step against ~10^-2 per step of a good retrieval. One such step in a batch blows
    up the critic's loss (PPO's value loss 5e7, its explained variance 0) and the policy
    collapses. Clipping the reward, as DQN does on Atari, bounds the targets; ``floor`` is
    chosen below every ordinary decision's reward and above a loss's, so that a loss still
    costs more than any episode that flies on. The episode statistics of SB3's ``Monitor``
    (inside) and every evaluation see the environment's own rewards.

    Parameters
    ----------
    venv : VecEnv
        The training environments.
    floor : float
        The lowest reward the learner sees (negative).
    """

    def __init__(self, venv: VecEnv, floor: float):
        super().__init__(venv)
        floor = float(floor)
        if not np.isfinite(floor) or floor >= 0:
            raise ValueError(f"reward_floor must be a finite negative number, got {floor!r}")
        self.floor = floor

    def reset(self) -> VecEnvObs:
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        observations, rewards, dones, infos = self.venv.step_wait()
        return observations, np.maximum(rewards, self.floor), dones, infos
