"""Results pages: provenance header, the README's headline block, the headline rows."""

import os
import platform

import pytest

from agents.benchmark import headline_table
from agents.benchmark.pages import HEADLINE_END, HEADLINE_START, replace_block, write_page


def _entry(kind, mean, lo, hi, training=None):
    scenario = {"kind": kind, "cost": {"mean": mean, "ci95": [lo, hi]}}
    if training:
        scenario["training"] = training
    return {"kind": kind, "scenarios": {"perturbed": scenario}}


def test_page_header_names_command_date_machine_and_versions(tmp_path):
    page = write_page(tmp_path / "sub" / "page.md", "A title", "| a |\n|---|", command="make x")
    text = page.read_text()
    assert text.startswith("# A title\n")
    assert "- command: `make x`" in text
    assert f"{os.cpu_count()} cores" in text and platform.machine() in text
    assert f"Python {platform.python_version()}" in text and "numpy " in text
    assert text.rstrip().endswith("| a |\n|---|")


def test_replace_block_replaces_only_between_the_markers():
    text = f"before\n{HEADLINE_START}\nold\n{HEADLINE_END}\nafter\n"
    assert replace_block(text, "new") == f"before\n{HEADLINE_START}\nnew\n{HEADLINE_END}\nafter\n"
    with pytest.raises(ValueError, match="expected one"):
        replace_block("no markers", "new")
    with pytest.raises(ValueError, match="expected one"):
        replace_block(text + HEADLINE_START, "new")


def test_headline_rows_pick_the_best_rl_policy_and_keep_other_environments():
    summary = {
        "envs": {
            "tether_env/RigidTetherRetrieval-v0": {
                "policies": {
                    "rhc": _entry("rhc", 8.5, 8.0, 9.0),
                    "baseline": _entry("baseline", 10.0, 9.0, 11.0),
                    "ppo": _entry(
                        "rl",
                        12.0,
                        11.0,
                        13.0,
                        {"timesteps": [100], "samples": [1000], "wall_s": [60]},
                    ),
                    "sac": _entry(
                        "rl",
                        90.0,
                        80.0,
                        99.0,
                        {"timesteps": [200], "samples": [2000], "wall_s": [120]},
                    ),
                }
            }
        }
    }
    previous = "| F15Fault-v0 | hard_over | 1 | 2 | 3 | 4 |\n| RigidTetherRetrieval-v0 | old |"
    table = headline_table(summary, previous).splitlines()
    assert table[0].startswith("| environment |") and table[1].startswith("|---")
    assert table[2] == "| F15Fault-v0 | hard_over | 1 | 2 | 3 | 4 |"  # not in this run: kept
    assert len(table) == 4 and "old" not in table[3]
    assert "| ppo 12 [11, 13] |" in table[3] and "sac" not in table[3]
    assert "| 8.5 [8, 9] |" in table[3] and "| 10 [9, 11] |" in table[3]
    assert "1,000 samples, 1.0 min" in table[3]


def test_a_script_writes_what_it_printed_as_its_results_page(tmp_path, capsys):
    from script_loading import load_script

    page = tmp_path / "table1.md"
    load_script("table1.py").main(["--degrees", "20", "--repeat", "1", "--page", str(page)])
    printed = capsys.readouterr().out.rstrip()
    text = page.read_text()
    assert text.startswith("# Table 1 of Williams, reproduced\n")
    assert "--page" in text.splitlines()[2]  # the command that wrote it
    assert f"```text\n{printed}\n```" in text
