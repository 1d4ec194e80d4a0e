"""The benchmarks' target table and profile line, and short runs of the new speed benchmarks."""

import time

import numpy as np
import pytest
from script_loading import load_script

from controllers.profiling import TargetTable, profile_top


def test_target_rows_are_met_exactly_when_every_bound_holds():
    table = TargetTable("t")
    assert table.add("fast", 0.4, "ms", target=0.5) is True
    assert table.add("slow", 0.6, "ms", target=0.5) is False
    assert table.add("rate", 9e3, "steps/s", target=8e3, higher_is_better=True) is True
    assert table.add("ratio only", 1.0, "ms", ratio=12.0, ratio_target=15.0) is False
    assert (
        table.add("both, ratio fails", 0.1, "ms", target=1.0, ratio=2.0, ratio_target=3.0) is False
    )
    assert table.add("nan", float("nan"), "ms", target=1.0, higher_is_better=True) is False
    assert table.add("no target", 3.0, "ms") is None
    assert [row.met for row in table.rows] == [True, False, True, False, False, False, None]


def test_the_printed_table_says_met_and_not_met(capsys):
    table = TargetTable("speed")
    table.add("a", 1.0, "ms", target=2.0, peer="peer 3 ms", ratio=3.0, ratio_label="peer/ours")
    table.add("b", 5.0, "ms", target=2.0)
    table.print()
    out = capsys.readouterr().out.splitlines()
    assert out[1] == "speed"
    row_a, row_b = out[3], out[4]
    assert row_a.startswith("a ") and row_a.endswith("met") and "3.00x peer/ours" in row_a
    assert row_b.endswith("NOT met") and "<= 2 ms" in row_b


def _busy(seconds):
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


def _hot():
    _busy(2e-3)


def _cold():
    _busy(2e-4)


def test_profile_top_names_the_function_with_the_most_own_time_first():
    line = profile_top(lambda: (_hot(), _cold()), 5, top=2)
    first, second = line.split("; ")
    assert first.startswith("_busy") or first.startswith("_hot")
    assert "test_profiling.py" in line or "built-in" in line
    share = float(first.rsplit(" ", 1)[1].rstrip("%"))
    assert 0 < share <= 100


@pytest.mark.parametrize(
    ("script", "argv", "rows"),
    [
        ("bench_rhc.py", ["--decisions", "4"], ["rigid tether decision", "flexible tether"]),
        ("bench_f15_control.py", ["--episode-time", "0.3"], ["rhc+filter decision", "SR-UKF step"]),
    ],
)
def test_the_new_benchmarks_print_a_row_per_target(script, argv, rows, capsys):
    load_script(script).main(argv)
    out = capsys.readouterr().out.splitlines()
    for name in rows:
        # The table's row ("met" or "NOT met" closes it), not the summary line before it.
        (row,) = [line for line in out if line.startswith(name) and line.endswith("met")]
        tokens = row.split()
        value = next(
            float(t) for t, unit in zip(tokens[:-1], tokens[1:], strict=True) if unit == "ms"
        )
        assert np.isfinite(value) and value > 0
