"""Rollout demo, `make demo`: what every environment does before any training.

For each environment: random-action throughput of a batch of environments (env-steps
per second), the scripted and random policies' episode metrics, and a GIF of one
scripted episode under runs/demo/.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Literal

import jax
import numpy as np
import tyro
from rich.console import Console
from rich.table import Table

import envs
from envs.throughput import best_times, jax_runner, make_rollout, rollout_inputs


@dataclasses.dataclass(frozen=True)
class DemoConfig:
    """Roll out the environments, print steps/s and metrics, write GIFs."""

    env: str = "all"
    """An environment name (see envs.names()), or 'all'."""
    n_envs: int = 1024
    """Environments stepped together for the throughput figure."""
    n_steps: int = 100
    """Steps per throughput rollout."""
    n_episodes: int = 256
    """Episodes per policy for the metrics."""
    gif_policy: Literal["scripted", "random"] = "scripted"
    """Policy of the GIF episode."""
    out: Path = Path("runs/demo")
    """Folder for the GIFs."""
    seed: int = 0


def run(config: DemoConfig) -> None:
    """Raises ValueError, saying what is allowed, for a bad setting."""
    names = envs.names() if config.env == "all" else (config.env,)
    for value, name in ((config.n_envs, "n_envs"), (config.n_steps, "n_steps"), (config.n_episodes, "n_episodes")):
        if value < 1:
            raise ValueError(f"{name} must be >= 1, got {value}")
    envs_made = [envs.make(name) for name in names]  # unknown names fail here, before any compilation
    console = Console()
    table = Table(title=f"marljax environments on {jax.devices()[0].platform}")
    for column in ("env", "agents", f"env-steps/s (B={config.n_envs})", "scripted return", "random return"):
        table.add_column(column)
    key = jax.random.key(config.seed)
    for name, env in zip(names, envs_made):
        venv = envs.VecEnv(env, config.n_envs)
        inputs = [rollout_inputs(venv, config.n_steps, seed) for seed in range(4)]
        rate = config.n_envs * config.n_steps / best_times({name: jax_runner(make_rollout(venv), inputs)})[name]
        returns = {p: envs.evaluate(env, key, p, config.n_episodes)["return"] for p in ("scripted", "random")}
        gif = envs.save_gif(env, envs.record_episode(env, key, config.gif_policy), config.out / f"{name}.gif")
        table.add_row(
            name,
            str(env.n_agents),
            f"{rate:,.0f}",
            *(f"{np.mean(r):.1f} ± {np.std(r):.1f}" for r in returns.values()),
        )
        console.print(f"{name}: {rate:,.0f} env-steps/s, GIF {gif}")
    console.print(table)


def main(args: list[str] | None = None) -> None:
    try:
        run(tyro.cli(DemoConfig, args=args))
    except ValueError as error:  # bad environment names and settings
        raise SystemExit(f"error: {error}") from None


if __name__ == "__main__":
    main()
