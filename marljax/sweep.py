"""Seed sweeps across devices: the seed axis sharded over `jax.devices()`.

The same program runs on one CPU, on several accelerators, or on several hosts
(after `jax.distributed.initialize()`): the train state's leading seed axis is laid
out over a one-axis device mesh, and XLA partitions the vmapped run along it.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec


def seed_numbers(first_seed: int, n_seeds: int, stride: int = 1) -> list[int]:
    """The seeds of a sweep: first_seed, first_seed + stride, ... (`TrainConfig.seed`,
    `seeds`, `seed_stride`); chapter 4's 1, 2001, ..., 8001 are (1, 5, 2000)."""
    return [first_seed + stride * i for i in range(n_seeds)]


def config_seeds(config: Any) -> list[int]:
    """The seeds of a config's sweep."""
    return seed_numbers(config.seed, config.seeds, config.seed_stride)


def seed_keys(first_seed: int, n_seeds: int, stride: int = 1) -> jax.Array:
    """One typed key per seed of `seed_numbers(first_seed, n_seeds, stride)`."""
    return jax.vmap(jax.random.key)(jnp.asarray(seed_numbers(first_seed, n_seeds, stride)))


def config_keys(config: Any) -> jax.Array:
    """The training keys of a config's sweep, one per seed of `config_seeds`."""
    return seed_keys(config.seed, config.seeds, config.seed_stride)


def seed_sharding(n_seeds: int) -> NamedSharding:
    """Shards a leading seed axis over as many devices as divide the number of seeds."""
    devices = jax.devices()
    used = math.gcd(n_seeds, len(devices))
    mesh = Mesh(np.array(devices[:used]), ("seed",))
    return NamedSharding(mesh, PartitionSpec("seed"))


def evaluation_keys(first_seed: int, n_seeds: int, stride: int = 1) -> jax.Array:
    """The keys of every seed's evaluation after training: its training key folded with 1, so
    that the evaluation's episodes differ from those seen during training."""
    return jax.vmap(lambda key: jax.random.fold_in(key, 1))(seed_keys(first_seed, n_seeds, stride))


def evaluate_seeds(trainer: Any, actors: Any, n_episodes: int | None = None, message_noise: float = 0.0, env: Any = None) -> dict:
    """Per-episode metrics `{metric: [seeds, episodes]}` (numpy) of every seed's greedy policy,
    `actors` holding a leading seed axis: `n_episodes` each (default the config's
    `final_eval_episodes`), in the trained environment or in `env` (`Trainer.evaluate`)."""
    config = trainer.config
    n = config.final_eval_episodes if n_episodes is None else n_episodes
    trainer.greedy_policy(None, message_noise, env)  # refuses bad noise or an environment the actors cannot run, eagerly
    run = jax.jit(jax.vmap(lambda actor, key: trainer.evaluate(actor, key, n, message_noise, env)))
    return jax.device_get(run(actors, evaluation_keys(config.seed, config.seeds, config.seed_stride)))
