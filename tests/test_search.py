"""scripts/search.py: variants of a config trained on training seeds, scored on tuning seeds."""

import csv
import json
import shutil

import pytest
import yaml
from script_loading import load_script

from agents.training import EVAL_SEEDS, TUNING_SEEDS

RIGID = "tether_env/RigidTetherRetrieval-v0"


def test_tuning_seeds_are_disjoint_from_the_evaluation_and_training_seeds():
    assert not set(TUNING_SEEDS) & set(EVAL_SEEDS)
    assert min(TUNING_SEEDS) > 100  # the shipped agents train on seeds 0-4, the search on 100


def test_a_variant_is_the_base_entry_with_its_keys_replaced(tmp_path):
    search = load_script("search.py")
    base = tmp_path / "ppo.yml"
    base.write_text(f"{RIGID}:\n  n_timesteps: 10\n  gamma: 0.99\n  n_steps: 64\n")
    variants = tmp_path / "search.yml"
    variants.write_text(f"{RIGID}:\n  ppo:\n    base: {{}}\n    short: {{gamma: 0.9}}\n")
    configs = search.variant_configs("ppo", RIGID, variants, base)
    assert configs == {
        "base": {"n_timesteps": 10, "gamma": 0.99, "n_steps": 64},
        "short": {"n_timesteps": 10, "gamma": 0.9, "n_steps": 64},
    }


def test_the_search_trains_each_variant_and_scores_it_on_the_tuning_seeds(tmp_path):
    search = load_script("search.py")
    base = tmp_path / "ppo.yml"
    base.write_text(
        f"{RIGID}:\n  n_timesteps: 128\n  n_envs: 1\n  n_steps: 64\n  batch_size: 32\n"
        "  n_epochs: 1\n  env_kwargs: {episode_time: 0.3}\n"
    )
    variants = tmp_path / "search.yml"
    variants.write_text(
        f"{RIGID}:\n  ppo:\n    base: {{}}\n    low_lr: {{learning_rate: 1.0e-5}}\n"
    )
    arguments = [
        "--algo", "ppo", "--env", RIGID, "--base-config", str(base),
        "--search-file", str(variants), "--runs", str(tmp_path / "runs"),
        "--out", str(tmp_path / "out"), "--eval-freq", "64", "--tuning-episodes", "2",
        "--workers", "1", "--no-progress",
    ]  # fmt: skip
    search.main(arguments)
    slug = "ppo_tether_env_RigidTetherRetrieval-v0"
    for variant in ("base", "low_lr"):
        run = tmp_path / "runs" / slug / variant / "seed100"
        metadata = json.loads((run / "metadata.json").read_text())
        assert metadata["eval_seeds"] == list(TUNING_SEEDS[:2]) and metadata["seed"] == 100
        trained_with = yaml.safe_load((run.parent / "config.yml").read_text())[RIGID]
        assert trained_with.get("learning_rate") == (1e-5 if variant == "low_lr" else None)
    with open(tmp_path / "out" / f"{slug}.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert {row["variant"] for row in rows} == {"base", "low_lr"}
    assert {int(row["timesteps"]) for row in rows} == {64, 128}
    page = (tmp_path / "out" / f"{slug}.md").read_text()
    assert "| low_lr | 100 |" in page and "never on the evaluation seeds" in page
    # --report-only rewrites the pages from the runs as they stand.
    (tmp_path / "out" / f"{slug}.md").unlink()
    search.main([*arguments, "--report-only"])
    assert "| low_lr | 100 |" in (tmp_path / "out" / f"{slug}.md").read_text()
    # --variant trains only the variants named; a variant whose run is gone keeps its CSV rows.
    shutil.rmtree(tmp_path / "runs" / slug / "low_lr")
    search.main([*arguments, "--variant", "base", "--timesteps", "192"])
    with open(tmp_path / "out" / f"{slug}.csv") as handle:
        rows = list(csv.DictReader(handle))
    decisions = {(row["variant"], int(row["timesteps"])) for row in rows}
    resumed = {("base", 64), ("base", 128), ("base", 192)}
    assert decisions == resumed | {("low_lr", 64), ("low_lr", 128)}
    assert not (tmp_path / "runs" / slug / "low_lr" / "seed100").exists()
    assert "| low_lr | 100 |" in (tmp_path / "out" / f"{slug}.md").read_text()


def test_a_variant_not_in_the_search_file_is_named_in_the_error(tmp_path, capsys):
    search = load_script("search.py")
    variants = tmp_path / "search.yml"
    variants.write_text(f"{RIGID}:\n  ppo:\n    base: {{}}\n")
    with pytest.raises(SystemExit):
        search.main(
            ["--algo", "ppo", "--env", RIGID, "--search-file", str(variants),
             "--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "out"),
             "--variant", "bsae"]
        )  # fmt: skip
    assert "bsae" in capsys.readouterr().err


def test_a_report_without_runs_or_recorded_rows_names_the_missing_variant(tmp_path):
    search = load_script("search.py")
    variants = tmp_path / "search.yml"
    variants.write_text(f"{RIGID}:\n  ppo:\n    never_trained: {{}}\n")
    with pytest.raises(SystemExit, match="never_trained"):
        search.main(
            ["--algo", "ppo", "--env", RIGID, "--search-file", str(variants),
             "--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "out"), "--report-only"]
        )  # fmt: skip
