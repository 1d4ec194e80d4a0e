"""Helpers of the speed benchmarks: a compact table of targets, and the top of a profile.

Every benchmark of ``make bench`` prints its figures beside a peer measured in the same run;
:class:`TargetTable` adds the target and whether it is met, and for a missed target
:func:`profile_top` says in one line where the time goes.
"""

import cProfile
import math
import os
import pstats
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["TargetTable", "first_call_seconds", "interleaved", "profile_top"]


def interleaved(
    calls: list[Callable[[], object]],
    rounds: int = 7,
    minimum_seconds: float = 0.05,
    clock: Callable[[], float] = time.perf_counter,
) -> list[float]:
    """Seconds per call of each callable, the best of ``rounds`` rounds that run them in turn
    (each for at least ``minimum_seconds`` of ``clock``), so that a load that comes and goes
    falls on every callable alike."""
    best = [float("inf")] * len(calls)
    for _ in range(rounds):
        for k, call in enumerate(calls):
            start, n = clock(), 0
            while True:
                call()
                n += 1
                elapsed = clock() - start
                if elapsed >= minimum_seconds:
                    break
            best[k] = min(best[k], elapsed / n)
    return best


def first_call_seconds(snippet: str, cache_dir: str) -> tuple[float, ...]:
    """The numbers ``snippet`` prints, run by a fresh interpreter with numba's cache in
    ``cache_dir`` (empty: the compile time; filled by a previous call: the cached first call)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run(
        [sys.executable, "-c", snippet], env=env, capture_output=True, text=True, check=True
    )
    return tuple(float(v) for v in out.stdout.split())


def profile_top(function: Callable[[], object], calls: int, *, top: int = 4) -> str:
    """One line: the functions with the most own time while ``function()`` runs ``calls`` times.

    Parameters
    ----------
    function : callable
        Called without arguments.
    calls : int
        Number of calls profiled (enough for a stable split, few enough to stay short).
    top : int
        Entries listed.

    Returns
    -------
    str
        ``"name (file:line) p%; ..."``, p the share of the total own time (profiler overhead
        included, so small functions are inflated).
    """
    profiler = cProfile.Profile()
    profiler.enable()
    for _ in range(calls):
        function()
    profiler.disable()
    stats = pstats.Stats(profiler).stats  # {(file, line, name): (cc, nc, tottime, cumtime, ...)}
    total = sum(entry[2] for entry in stats.values()) or 1.0
    ranked = sorted(stats.items(), key=lambda item: item[1][2], reverse=True)[:top]
    parts = []
    for (filename, line, name), entry in ranked:
        where = f"{Path(filename).name}:{line}" if line else "built-in"
        parts.append(f"{name} ({where}) {100.0 * entry[2] / total:.0f}%")
    return "; ".join(parts)


@dataclass
class _Row:
    figure: str
    value: float
    unit: str
    peer: str
    ratio: str
    target: str
    met: bool | None


@dataclass
class TargetTable:
    """Rows of (figure, value, peer, ratio, target, met), printed as one compact table.

    Attributes
    ----------
    title : str
    rows : list
        Added by :meth:`add`.
    """

    title: str
    rows: list = field(default_factory=list)

    def add(
        self,
        figure: str,
        value: float,
        unit: str,
        *,
        target: float | None = None,
        higher_is_better: bool = False,
        peer: str = "—",
        ratio: float | None = None,
        ratio_target: float | None = None,
        ratio_label: str = "",
    ) -> bool | None:
        """Add one row; returns whether its targets are met (None when it has none).

        Parameters
        ----------
        figure : str
            What is measured.
        value : float
            The figure, in ``unit``.
        unit : str
        target : float, optional
            Bound on ``value``: an upper bound unless ``higher_is_better``.
        higher_is_better : bool
        peer : str
            The peer's figure in the same run, as text.
        ratio : float, optional
            The comparison with the peer (the higher the better, e.g. peer time / ours).
        ratio_target : float, optional
            Lower bound on ``ratio``.
        ratio_label : str
            How the ratio is formed, e.g. "peer/ours".
        """
        checks, targets = [], []
        if target is not None:
            targets.append(f"{'>=' if higher_is_better else '<='} {target:g} {unit}")
            ok = value >= target if higher_is_better else value <= target
            checks.append(bool(ok) and math.isfinite(value))
        if ratio_target is not None:
            targets.append(f"{ratio_label or 'ratio'} >= {ratio_target:.3g}x")
            checks.append(ratio is not None and ratio >= ratio_target)
        met = all(checks) if checks else None
        ratio_text = "—" if ratio is None else f"{ratio:.2f}x {ratio_label}".strip()
        self.rows.append(
            _Row(figure, value, unit, peer, ratio_text, ", ".join(targets) or "—", met)
        )
        return met

    def print(self) -> None:
        """The table, one row per figure."""
        print(f"\n{self.title}")
        header = ("figure", "value", "peer (same run)", "ratio", "target", "met")
        widths = [max(len(header[0]), *(len(r.figure) for r in self.rows)), 14, 24, 22, 32, 7]
        print("  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)).rstrip())
        for r in self.rows:
            cells = (
                r.figure,
                f"{r.value:.4g} {r.unit}",
                r.peer,
                r.ratio,
                r.target,
                {True: "met", False: "NOT met", None: "—"}[r.met],
            )
            print("  ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)).rstrip())
