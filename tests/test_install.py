"""A non-editable install works on its own: the shipped agents and the configs are package data,
found through the installed package from any working directory."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROBE = """
import json, pathlib, sys
import agents, controllers, tether_env
from agents.policy import load_agent, pretrained_runs
from agents.training import load_config
import gymnasium as gym
from controllers.evaluation import rollout

target = pathlib.Path(sys.argv[1]).resolve()
for module in (agents, controllers, tether_env):
    assert target in pathlib.Path(module.__file__).resolve().parents, module.__file__
runs = pretrained_runs()
config = load_config("ppo", "tether_env/RigidTetherRetrieval-v0")
env = gym.make("tether_env/RigidTetherRetrieval-v0", episode_time=0.5)
episode = rollout(env, load_agent("ppo/tether_env_RigidTetherRetrieval-v0/seed0"), seed=0)
steps = len(episode.rewards)
print(json.dumps({"runs": len(runs), "env_kwargs": config.env_kwargs, "steps": steps}))
"""


@pytest.mark.slow
def test_a_non_editable_install_loads_shipped_agents_from_any_directory(tmp_path):
    source = tmp_path / "source"
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, source / name if source.exists() else _mkdir(source) / name)
    for package in ("tether_env", "controllers", "agents"):
        shutil.copytree(
            ROOT / package, source / package, ignore=shutil.ignore_patterns("__pycache__")
        )
    target = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
         "--target", str(target), str(source)],
        check=True, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    workdir = _mkdir(tmp_path / "elsewhere")
    (workdir / "probe.py").write_text(PROBE)
    env = {**os.environ, "PYTHONPATH": str(target)}
    done = subprocess.run(
        [sys.executable, "probe.py", str(target)],
        cwd=workdir, env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    shipped = len(list((ROOT / "agents" / "pretrained").glob("**/seed*/metadata.json")))
    assert f'"runs": {shipped}' in done.stdout
    assert '"initial_state_std": [0.1, 0.05, 0.05, 0.02]' in done.stdout
    assert '"steps": 50' in done.stdout


def _mkdir(path: Path) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    return path


def test_runtime_requirements_are_ranges_and_the_formatter_is_pinned():
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    runtime = {_name(r): r for r in project["dependencies"]}
    assert {"jsbsim", "numba", "torch"} <= set(runtime)  # both plants and the kernels
    assert not [r for r in runtime.values() if "==" in r]  # no exact pin imposed on a user
    dev = {_name(r): r for r in project["optional-dependencies"]["dev"]}
    assert "==" in dev["ruff"]  # `make test` runs its formatter check


def _name(requirement: str) -> str:
    return requirement.split(";")[0].split("[")[0].split("=")[0].split(">")[0].split("<")[0].strip()


def test_make_without_a_suitable_python_names_the_version_it_needs(tmp_path):
    bin_dir = _mkdir(tmp_path / "bin")
    for tool in ("make", "sh"):
        (bin_dir / tool).symlink_to(shutil.which(tool))
    old = bin_dir / "python3"  # an interpreter that is too old
    old.write_text("#!/bin/sh\nexit 1\n")
    old.chmod(0o755)
    for name in ("Makefile", "pyproject.toml"):
        shutil.copy(ROOT / name, tmp_path / name)
    done = subprocess.run(
        ["make", "bootstrap"],
        cwd=tmp_path, env={"PATH": str(bin_dir)}, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode != 0
    assert "needs Python >= 3.11" in done.stderr and "PYTHON=" in done.stderr
    assert not (tmp_path / ".venv").exists()
