"""Argument checks shared by the environments: actions, reset options, start-state settings.

Every check raises a TypeError (not a number) or a ValueError (a number, but the wrong shape
or value) whose message names the argument and says what was expected and what came; episode
order violations raise :class:`ResetNeeded`.
"""

from collections.abc import Iterable, Mapping

import gymnasium as gym
import numpy as np

__all__ = [
    "ResetNeeded",
    "check_reset_options",
    "matrix",
    "numeric_array",
    "positive_integer",
    "reset_mask",
    "real_number",
    "state_std",
    "state_vector",
]


class ResetNeeded(gym.error.ResetNeeded, RuntimeError):
    """``step`` called when the episode has not started or has already ended.

    Gymnasium's own error of the same name (raised by its ``OrderEnforcing`` wrapper) and a
    RuntimeError, so that either ``except`` catches it.
    """


def numeric_array(value, name: str) -> np.ndarray:
    """``value`` as a float array; TypeError if it is a string, None or not numeric.

    ``np.asarray("0.5", dtype=float)`` parses the string, so a string action would pass a plain
    float conversion: numeric dtypes (bool, integer, float) are required instead.
    """
    if isinstance(value, str | bytes):
        raise TypeError(f"{name} must be numeric, got {type(value).__name__} {value!r}")
    array = np.asarray(value)
    if array.dtype.kind not in "biuf":
        raise TypeError(f"{name} must be a numeric array, got {value!r} (dtype {array.dtype})")
    return np.array(array, dtype=float)


def check_reset_options(options, valid: Iterable[str]) -> dict:
    """The reset ``options`` as a dict ({} for None); ValueError on a key not in ``valid``."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise TypeError(f"options must be a dict or None, got {type(options).__name__}")
    valid = tuple(valid)
    unknown = sorted(str(key) for key in options if key not in valid)
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown}; valid options: {list(valid)}")
    return dict(options)


def state_vector(value, name: str, size: int = 4, *, rows: int | None = None) -> np.ndarray:
    """A finite start state of ``size`` entries (or ``(rows, size)`` when ``rows`` is given and
    the value has one row per sub-environment)."""
    array = numeric_array(value, name)
    shapes = [(size,)] + ([] if rows is None else [(rows, size)])
    if array.shape not in shapes:
        expected = " or ".join(str(s) for s in shapes)
        raise ValueError(f"{name} must have shape {expected}, got {array.shape}")
    return array


def state_std(value, name: str = "initial_state_std", size: int = 4) -> np.ndarray | None:
    """Standard deviations of the start-state perturbation: None, a scalar (the same for every
    component) or ``size`` values, all finite and >= 0."""
    if value is None:
        return None
    array = numeric_array(value, name)
    if array.ndim == 0:
        array = np.full(size, float(array))
    if array.shape != (size,):
        raise ValueError(f"{name} must be a scalar or have shape ({size},), got {array.shape}")
    if not (np.all(np.isfinite(array)) and np.all(array >= 0.0)):
        raise ValueError(f"{name} must be finite and >= 0, got {array}")
    return array


def real_number(value, name: str, *, low: float = -np.inf, low_inclusive: bool = True) -> float:
    """A finite real number (not a bool) above ``low``; TypeError / ValueError naming ``name``."""
    array = numeric_array(value, name)
    if array.ndim != 0 or isinstance(value, bool | np.bool_):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    number = float(array)
    above = number >= low if low_inclusive else number > low
    if not (np.isfinite(number) and above):
        bound = "" if low == -np.inf else f" {'>=' if low_inclusive else '>'} {low:g}"
        raise ValueError(f"{name} must be a finite number{bound}, got {value!r}")
    return number


def positive_integer(value, name: str) -> int:
    """An integer >= 1 (integral floats accepted); TypeError / ValueError naming ``name``."""
    number = real_number(value, name, low=1.0)
    if number != int(number):
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(number)


def matrix(value, name: str, shape: tuple) -> np.ndarray:
    """A finite float array of exactly ``shape``."""
    array = numeric_array(value, name)
    if array.shape != shape or not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be a finite array of shape {shape}, got {array!r}")
    return array


def reset_mask(mask, num_envs: int) -> np.ndarray:
    """The sub-environments a vector environment's reset restarts: all when ``mask`` is None,
    else a copy of ``options["reset_mask"]``, checked as Gymnasium's vector environments do (a
    numpy bool array of shape (num_envs,) with at least one True entry)."""
    if mask is None:
        return np.ones(num_envs, dtype=bool)
    if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_:
        raise TypeError(f'options["reset_mask"] must be a numpy bool array, got {mask!r}')
    if mask.shape != (num_envs,) or not mask.any():
        raise ValueError(
            f'options["reset_mask"] must have shape ({num_envs},) and a True entry, got {mask!r}'
        )
    return mask.copy()
