"""One cell of a table: train an algorithm on an environment over the budget's seeds (one
vmapped program), evaluate the greedy policies, and keep the results.

A cell's results live in `<results>/cells/<name>.json` (the config, the evaluation of every
metric per seed and pooled, the learning curves, the wall time) and `<name>.actor.msgpack`
(the trained actors of every seed, for the figures and the corrupted-memory evaluation).
Both are written to a temporary file and renamed, and a cell whose files exist is not run
again: an interrupted experiment loses at most the cell it was running.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

import jax
import numpy as np
from flax import serialization

from marljax import report
from marljax.config import TrainConfig
from marljax.run import config_from_json, config_to_json
from marljax.sweep import evaluate_seeds, seed_keys
from marljax.train import make_trainer


def _write_atomically(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(path.name + ".tmp")
    temporary.write_bytes(data)
    os.replace(temporary, path)


def evaluate(config: TrainConfig, actors: Any, message_noise: float = 0.0) -> dict:
    """Per-episode metrics `[seeds, episodes]` of every seed's greedy policy."""
    return evaluate_seeds(make_trainer(config), actors, message_noise=message_noise)


def run_cell(results_dir: Path, name: str, config: TrainConfig, log=print) -> dict:
    """The cell's record, training it first unless its files exist."""
    record_path = results_dir / "cells" / f"{name}.json"
    if record_path.exists():
        return json.loads(record_path.read_text())
    trainer = make_trainer(config)
    log(f"{name}: training {config.algo} on {config.env} ({config.n_agents} agents), {config.seeds} seeds")
    train = jax.jit(jax.vmap(trainer.train))
    start = time.perf_counter()
    states, metrics = jax.block_until_ready(train(seed_keys(config.seed, config.seeds)))
    seconds = time.perf_counter() - start
    if not np.all(np.asarray(metrics["finite"])):
        raise RuntimeError(f"{name}: a loss or parameter became NaN or inf")
    per_episode = evaluate_seeds(trainer, states.actor)
    summary = report.summarise(trainer.env, per_episode)
    record = {
        "name": name,
        "config": config_to_json(config),
        "seeds": list(range(config.seed, config.seed + config.seeds)),
        "episodes_per_seed": config.final_eval_episodes,
        "metrics": summary,
        "per_episode_return": np.asarray(per_episode["return"]).tolist(),
        "curve": {
            "episodes": np.asarray(metrics["episodes"])[0].tolist(),
            "eval_return": np.asarray(metrics["eval_return"]).tolist(),
        },
        "seconds": seconds,  # compilation included
        "frames_per_second": config.total_steps * config.seeds / seconds,
    }
    for metric in trainer.env.table_metrics:
        record.setdefault("per_episode", {})[metric] = np.asarray(per_episode[metric]).tolist()
    _write_atomically(results_dir / "cells" / f"{name}.actor.msgpack", serialization.to_bytes(jax.device_get(states.actor)))
    _write_atomically(record_path, (json.dumps(record, indent=1) + "\n").encode())
    log(f"{name}: reward {summary['return']['mean']:.2f} ± {summary['return']['std']:.2f} in {seconds:.0f} s")
    return record


def load_actors(results_dir: Path, record: dict) -> tuple[TrainConfig, Any]:
    """A finished cell's config and trained actors (every seed)."""
    config = config_from_json(record["config"])
    trainer = make_trainer(config)
    like = jax.eval_shape(jax.vmap(trainer.init_actor), seed_keys(config.seed, config.seeds))
    like = jax.tree.map(lambda x: np.zeros(x.shape, x.dtype), like)
    data = (results_dir / "cells" / f"{record['name']}.actor.msgpack").read_bytes()
    return config, serialization.from_bytes(like, data)


def cell_summary(record: dict) -> dict:
    """metric -> (mean, std) of a record, for the tables."""
    return {name: (cell["mean"], cell["std"]) for name, cell in record["metrics"].items()}
