"""Rollout demo, `make demo`: what every environment does before any training.

For each environment: random-action throughput of a batch of environments (env-steps
per second), the scripted and random policies' episode metrics, and a GIF of one
scripted episode under runs/demo/. With `--results FILE` it also writes every metric of
both policies as a markdown table: the reference numbers that envs/README.md quotes
(experiments/results/environment_policies*.md), which depend on the seed and the episode
count, not on the machine's load.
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

    env: tuple[str, ...] = ("all",)
    """Environment names (see envs.names()), or 'all'."""
    preset: str | None = None
    """A team size of each environment's presets (e.g. 'scalable': table 4.1's N = 10 and 8);
    the environments without one are left out."""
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
    gifs: bool = True
    """Write a GIF per environment."""
    throughput: bool = True
    """Time the random-action rollouts."""
    results: Path | None = None
    """Also write both policies' metrics (mean ± std over the episodes) to this markdown file."""
    seed: int = 0


def run(config: DemoConfig) -> None:
    """Raises ValueError, saying what is allowed, for a bad setting."""
    if not config.env:
        raise ValueError(f"choose at least one environment: 'all' or some of {', '.join(envs.names())}")
    names = envs.names() if "all" in config.env else config.env
    for value, name in ((config.n_envs, "n_envs"), (config.n_steps, "n_steps"), (config.n_episodes, "n_episodes")):
        if value < 1:
            raise ValueError(f"{name} must be >= 1, got {value}")
    if config.preset is not None:
        names = tuple(name for name in names if config.preset in envs.make(name).presets)
        if not names:
            raise ValueError(f"no chosen environment has the preset {config.preset!r}")
    envs_made = [envs.make(name, preset=config.preset) for name in names]  # bad names fail here, before compiling
    console = Console()
    table = Table(title=f"marljax environments on {jax.devices()[0].platform}")
    for column in ("env", "agents", f"env-steps/s (B={config.n_envs})", "scripted return", "random return"):
        table.add_column(column)
    key = jax.random.key(config.seed)
    metrics = {}
    for name, env in zip(names, envs_made):
        rate = "not timed"
        if config.throughput:
            venv = envs.VecEnv(env, config.n_envs)
            inputs = [rollout_inputs(venv, config.n_steps, seed) for seed in range(4)]
            seconds = best_times({name: jax_runner(make_rollout(venv), inputs)})[name]
            rate = f"{config.n_envs * config.n_steps / seconds:,.0f}"
        episodes = {p: envs.evaluate(env, key, p, config.n_episodes) for p in ("scripted", "random")}
        metrics[f"{name}, N = {env.n_agents}"] = episodes
        table.add_row(name, str(env.n_agents), rate, *(_mean_std(e["return"], 1) for e in episodes.values()))
        gif = "none"
        if config.gifs:
            gif = envs.save_gif(env, envs.record_episode(env, key, config.gif_policy), config.out / f"{name}.gif")
        console.print(f"{name}: {rate} env-steps/s, GIF {gif}")
    console.print(table)
    if config.results is not None:
        config.results.parent.mkdir(parents=True, exist_ok=True)
        config.results.write_text(policy_table(metrics, config))
        console.print(f"wrote {config.results}")


def policy_table(metrics: dict[str, dict[str, dict[str, np.ndarray]]], config: DemoConfig) -> str:
    """Markdown: a row per environment and metric, the scripted and random policies' mean ± std
    over their episodes (`metrics[label][policy][metric]`, one value per episode)."""
    preset = f" --preset {config.preset}" if config.preset else ""
    lines = [
        "# The scripted and random policies on every environment",
        "",
        f"Written by `python -m marljax.demo --env {' '.join(config.env)}{preset} --n-episodes {config.n_episodes}"
        f" --seed {config.seed} --results FILE` (jax {jax.__version__} on {jax.devices()[0].platform}):"
        f" {config.n_episodes} episodes per policy from one key, mean ± std over the episodes."
        " `return` is the team's (the shared reward summed over the episode), `length` the steps played, and the"
        " others each environment's metrics as envs/README.md defines them (their reduction over the episode:"
        " `env.metrics`). Actions are each environment's default (discrete but for Waterworld's); the random policy"
        " draws each uniformly, the scripted one is the environment's own (envs/README.md).",
        "",
        "| environment | metric | scripted | random |",
        "|---|---|---:|---:|",
    ]
    for label, policies in metrics.items():
        for metric in ["return", "length", *sorted(set(policies["scripted"]) - {"return", "length"})]:
            cells = (_mean_std(policies[p][metric], 2) for p in ("scripted", "random"))
            lines.append(f"| {label} | {metric} | {' | '.join(cells)} |")
    return "\n".join(lines) + "\n"


def _mean_std(values: np.ndarray, decimals: int) -> str:
    return f"{np.mean(values):.{decimals}f} ± {np.std(values):.{decimals}f}"


def main(args: list[str] | None = None) -> None:
    try:
        run(tyro.cli(DemoConfig, args=args))
    except ValueError as error:  # bad environment names and settings
        raise SystemExit(f"error: {error}") from None


if __name__ == "__main__":
    main()
