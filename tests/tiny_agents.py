"""Tiny RL agents trained inside a test, in the layout the benchmark discovers."""

from pathlib import Path

from agents.training import EVAL_SEEDS, train


def train_tiny_ppo(root: Path, env_id: str, entry: str, timesteps: int, variant: str = "") -> Path:
    """Train PPO on ``env_id`` for ``timesteps`` into ``root/<variant>/ppo/<env id>/seed0``
    (the pretrained layout; ``variant="filter"`` for agents trained on estimates) and return
    ``root``.

    ``entry`` holds the YAML lines of the configuration under the environment id (indented by
    two spaces, ``n_timesteps`` aside); it is written to ``root/ppo.yml``. The run evaluates
    once, at its end, on the first evaluation seed.
    """
    config = root / "ppo.yml"
    config.write_text(f"{env_id}:\n  n_timesteps: {timesteps}\n{entry}")
    train(
        "ppo",
        env_id,
        seed=0,
        out_dir=root / variant / "ppo" / env_id.replace("/", "_") / "seed0",
        config_path=config,
        timesteps=timesteps,
        eval_freq=timesteps,
        eval_seeds=EVAL_SEEDS[:1],
        progress_bar=False,
    )
    return root
