"""The arguments of :func:`~controllers.pseudospectral.solver.solve_ocp` checked, and its first
guess built from them."""

import math

import numpy as np

from controllers.pseudospectral.nodes import (
    jgl_nodes,
)
from controllers.pseudospectral.problem import (
    OptimalControlProblem,
    float_array,
    integer_at_least,
    real_scalar,
)
from controllers.pseudospectral.result import OCPResult

__all__ = ["check_inputs", "check_options", "guess_part", "initial_guess"]

# Option sets (each value with its type) that passed check_options: a receding-horizon
# controller solves with the same options at every decision, and their validation (the nodes'
# among them) would cost more than a warm iteration's assembly.
_VALID_OPTIONS: set = set()


def check_inputs(problem, x0, t0, options):
    """Validated (x0, t0); raises TypeError / ValueError naming the offending argument."""
    if not isinstance(problem, OptimalControlProblem):
        raise TypeError(f"problem must be an OptimalControlProblem, got {type(problem).__name__}")
    x0 = float_array("x0", x0)
    if x0.shape != (problem.n_states,):
        raise ValueError(f"x0 must have shape ({problem.n_states},), got {x0.shape}")
    if not math.isfinite(x0.sum()) and not np.all(np.isfinite(x0)):
        raise ValueError(f"x0 contains NaN or inf: {x0}")
    t0 = real_scalar("t0", t0)
    if not math.isfinite(t0):
        raise ValueError(f"t0 must be finite, got {t0!r}")
    try:
        key = tuple((type(value), value) for value in options.values())
        known = key in _VALID_OPTIONS
    except TypeError:  # an unhashable option: validated (and rejected) below
        key, known = None, False
    if not known:
        check_options(options)
        if key is not None and len(_VALID_OPTIONS) < 256:
            _VALID_OPTIONS.add(key)
    return x0, t0


def check_options(options):
    """TypeError / ValueError naming the first invalid solver option."""
    integer_at_least("degree", options["degree"], 2)
    jgl_nodes(options["degree"], options["alpha"], options["beta"])  # validates alpha, beta
    for name, choices in (
        ("method", ("newton", "ql")),
        ("terminal_costate", ("exact", "paper")),
        ("globalisation", ("line_search", "none")),
    ):
        if not (isinstance(options[name], str) and options[name] in choices):
            raise ValueError(f"{name} must be one of {choices}, got {options[name]!r}")
    for name in ("tol", "max_tail_ratio"):
        value = real_scalar(name, options[name])
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {options[name]!r}")
    integer_at_least("max_iter", options["max_iter"], 1)


def guess_part(name, value, shape):
    value = float_array(f"guess {name}", value)
    try:
        value = np.array(np.broadcast_to(value, shape))
    except ValueError:
        raise ValueError(
            f"guess {name} must have shape {shape} (nodal values) or broadcast to it, "
            f"got shape {value.shape}"
        ) from None
    if not np.all(np.isfinite(value)):
        raise ValueError(f"guess {name} contains NaN or inf")
    return value


def initial_guess(problem, guess, t, x_desired, u_desired):
    """Nodal (x, u, lam) from a guess: None, an OCPResult, or a (x, u[, lam]) tuple."""
    k, n, m = len(t), problem.n_states, problem.n_controls
    shapes = ((k, n), (k, m), (k, n))
    if guess is None:
        return np.array(x_desired, dtype=float), np.array(u_desired, dtype=float), np.zeros((k, n))
    if isinstance(guess, OCPResult):
        found = (guess.x.shape[1:], guess.u.shape[1:])
        if found != ((n,), (m,)):
            raise ValueError(
                f"guess is the OCPResult of another problem: it has {found[0]} states and "
                f"{found[1]} controls per node, this problem ({n},) and ({m},)"
            )
        values = guess.interpolate(t, costate=True)  # fresh arrays from the interpolation
        # A sum is finite when every entry is (NaN and inf propagate); the elementwise test
        # only runs to tell an overflowing sum of finite values from a non-finite entry.
        if not all(math.isfinite(v.sum()) or np.isfinite(v).all() for v in values):
            raise ValueError(
                f"guess is an OCPResult with NaN or inf values (status {guess.status}: "
                f"{guess.message}); warm-start only from a successful result"
            )
        return values
    if not isinstance(guess, tuple | list) or not 2 <= len(guess) <= 3:
        raise TypeError(
            "guess must be None, an OCPResult or a tuple (x, u[, lam]), "
            f"got {type(guess).__name__}"
            + (f" of length {len(guess)}" if isinstance(guess, tuple | list) else "")
        )
    parts = list(guess) + [np.zeros((k, n))] * (3 - len(guess))
    return tuple(
        guess_part(name, value, shape)
        for name, value, shape in zip(("x", "u", "lam"), parts, shapes, strict=True)
    )
