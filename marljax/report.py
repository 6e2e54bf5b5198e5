"""Results of a run: the evaluation as JSON and as a table in the layout of table 3.1,
and learning curves as in figure 5.2."""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path

import jax
import matplotlib

matplotlib.use("Agg")  # files only, no screen
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def write_atomically(path: Path, data: str | bytes) -> None:
    """`path` whole or not at all: a temporary file beside it, on disk, then renamed over it,
    and (POSIX) the folder synced so that the rename too survives a power loss."""
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(temporary, "wb") as file:
        file.write(data.encode() if isinstance(data, str) else data)
        file.flush()
        os.fsync(file.fileno())
    os.replace(temporary, path)
    if hasattr(os, "O_DIRECTORY"):
        folder = os.open(path.parent, os.O_RDONLY | os.O_DIRECTORY)
        try:
            os.fsync(folder)
        finally:
            os.close(folder)


def machine() -> str:
    """The CPU model, core count, system and JAX platform, for results files."""
    cpu = platform.processor() or "unknown CPU"
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.machine()}, JAX on {jax.devices()[0].platform}"


def summarise(env, per_episode: dict) -> dict:
    """Mean and standard deviation of each metric over all episodes of all seeds
    (`per_episode[name]` is `[seeds, episodes]`), the reward first."""
    rows = {"return": "Reward", **{name: env.metrics[name].label for name in env.metrics}}
    summary = {}
    for name, label in rows.items():
        values = np.asarray(per_episode[name], dtype=float)
        summary[name] = {
            "label": label,
            "mean": float(values.mean()),
            "std": float(values.std()),
            "per_seed_mean": values.mean(axis=-1).tolist(),
        }
    return summary


def table(env, algo: str, summary: dict) -> str:
    """Markdown in the layout of table 3.1: one row per metric, mean ± std."""
    lines = [f"| Environment | Metric | {algo} |", "|---|---|---:|"]
    for i, name in enumerate(("return", *env.table_metrics)):
        cell = summary[name]
        lines.append(f"| {env.name if i == 0 else ''} | {cell['label']} | {cell['mean']:.2f} ± {cell['std']:.2f} |")
    return "\n".join(lines) + "\n"


def write_evaluation(
    run_dir: Path, env, algo: str, summary: dict, n_episodes: int, seeds: list[int], name: str = "eval"
) -> tuple[Path, Path]:
    """<name>.json (every metric) and <name>.md (the table's rows) in the run folder."""
    record = {"env": env.name, "algo": algo, "episodes_per_seed": n_episodes, "seeds": seeds, "metrics": summary}
    json_path, table_path = run_dir / f"{name}.json", run_dir / f"{name}.md"
    write_atomically(json_path, json.dumps(record, indent=2) + "\n")
    write_atomically(
        table_path,
        f"Evaluation of {algo} on {env.name} ({env.n_agents} agents):"
        f" {n_episodes} episodes per seed, seeds {seeds}, greedy policy.\n\n" + table(env, algo, summary),
    )
    return json_path, table_path


def plot_curves(
    path: Path, episodes: np.ndarray, returns: np.ndarray, title: str, train_returns: np.ndarray | None = None
) -> Path:
    """Reward against training episodes: the mean over seeds and a band from the lowest to
    the highest seed. `episodes` `[periods]`, `returns` `[seeds, periods]`."""
    figure, axes = plt.subplots(figsize=(6, 4))
    mean = returns.mean(axis=0)
    seeds = returns.shape[0]
    axes.plot(episodes, mean, label="greedy evaluation" + (f" (mean of {seeds} seeds, band: min to max)" if seeds > 1 else ""))
    axes.fill_between(episodes, returns.min(axis=0), returns.max(axis=0), alpha=0.25)
    if train_returns is not None:
        axes.plot(episodes, train_returns.mean(axis=0), linestyle="--", label="training episodes (exploring)")
    axes.set_xlabel("training episodes")
    axes.set_ylabel("reward (episode return)")
    axes.set_title(title)
    axes.legend(loc="lower right")
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return path
