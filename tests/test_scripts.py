"""The command-line reproductions print what they promise (shapes of --json)."""

import json

import pytest
from script_loading import load_script


def run_script(name, args, capsys):
    load_script(name).main(args)
    return capsys.readouterr().out


def test_table1_json_rows(capsys):
    out = json.loads(
        run_script("table1.py", ["--json", "--degrees", "30", "--repeat", "1"], capsys)
    )
    rows = {(row["method"], row["bc"]): row for row in out["rows"]}
    assert set(rows) >= {
        ("paper-npsol", "direct"),
        ("paper-proposed", "paper"),
        ("ql", "paper"),
        ("ql", "exact"),
        ("newton", "exact"),
    }
    for row in out["rows"]:
        assert set(row) >= {"N", "method", "bc", "J", "iterations", "success", "seconds"}
    assert abs(rows["ql", "paper"]["J"] - 11.0275088) < 2e-7


@pytest.mark.slow
def test_retrieval_json_run(capsys):
    out = json.loads(run_script("retrieval.py", ["--json", "--plants", "rigid"], capsys))
    run, paper = out["runs"]
    assert run["tension_bounds"] and not paper["tension_bounds"]
    # The applied tension never reaches the bounds here: the two variants fly the same one.
    assert paper["cost"] == pytest.approx(run["cost"], rel=1e-4)
    assert 0.0 <= paper["max_tension_difference"] < 0.01
    expected = {
        "plant",
        "orbits_to_0_1",
        "orbits_to_0_06",
        "final_lambda",
        "final_theta_deg",
        "max_abs_theta_deg",
        "min_tension_N",
        "max_tension_N",
        "cost",
        "latency_ms",
        "iterations_mean",
        "failures",
        "fallbacks",
        "wall_s",
    }
    assert expected <= set(run)
    assert set(run["latency_ms"]) == {"median", "p95", "max"}
    assert run["plant"] == "rigid" and run["failures"] == 0
    assert 0.9 < run["orbits_to_0_1"] < 1.2 and run["min_tension_N"] > 0
