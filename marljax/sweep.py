"""Seed sweeps across devices: the seed axis sharded over `jax.devices()`.

The same program runs on one CPU, on several accelerators, or on several hosts
(after `jax.distributed.initialize()`): the train state's leading seed axis is laid
out over a one-axis device mesh, and XLA partitions the vmapped run along it.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec


def seed_keys(first_seed: int, n_seeds: int) -> jax.Array:
    """One typed key per seed: seeds first_seed, first_seed + 1, ..."""
    return jax.vmap(jax.random.key)(jnp.arange(first_seed, first_seed + n_seeds))


def seed_sharding(n_seeds: int) -> NamedSharding:
    """Shards a leading seed axis over as many devices as divide the number of seeds."""
    devices = jax.devices()
    used = math.gcd(n_seeds, len(devices))
    mesh = Mesh(np.array(devices[:used]), ("seed",))
    return NamedSharding(mesh, PartitionSpec("seed"))
