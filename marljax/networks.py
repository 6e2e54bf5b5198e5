"""Flax modules over the whole agent axis: `[..., N, D] -> [..., N, out]`.

Parameter sharing is one switch: shared parameters are one network applied to every
agent's row, whatever the number of rows; independent parameters carry a leading agent axis
(`nn.vmap` over the agent axis, its size read from the input at `init`), so that N networks
train as one batched computation.

The LSTMs (`LSTMCell`) start their recurrent kernels orthogonal, as flax's do, but without
LAPACK: with jaxlib 0.10.2 on the CPU, two batched QR factorisations running at once on a
pool of two threads wait on each other for ever (a seed sweep's `jit(vmap(train))` of
ST-MARL or CDC hung at initialisation on this project's 2-core machine; tests/test_networks.py
holds the reproduction). `orthogonal` draws from the same distribution in plain jnp ops.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp


def orthogonal(scale: float = 1.0):
    """An initializer of uniformly (Haar) distributed orthogonal matrices, as
    `jax.nn.initializers.orthogonal` (columns on the last axis; orthonormal rows or columns,
    whichever side is smaller), by Gram-Schmidt rather than LAPACK's QR (the module
    docstring says why). Gram-Schmidt of a Gaussian matrix is its QR with R's diagonal
    positive, the sign convention that makes the draw Haar."""

    def init(key: jax.Array, shape: Sequence[int], dtype=jnp.float32) -> jax.Array:
        if len(shape) < 2:
            raise ValueError(f"orthogonal initializer needs a shape of at least 2 axes, got {tuple(shape)}")
        rows, cols = math.prod(shape[:-1]), shape[-1]
        a = jax.random.normal(key, (max(rows, cols), min(rows, cols)), jnp.float32)

        def column(j, q):
            v = a[:, j]
            for _ in range(2):  # twice: one pass leaves rounding error times the condition number
                v = v - q @ (q.T @ v)  # q's columns from j on are still zero
            return q.at[:, j].set(v / jnp.linalg.norm(v))

        q = jax.lax.fori_loop(0, a.shape[1], column, jnp.zeros_like(a))
        q = q if rows >= cols else q.T
        return (scale * q).reshape(shape).astype(dtype)

    return init


LSTMCell = functools.partial(nn.OptimizedLSTMCell, recurrent_kernel_init=orthogonal())
"""flax's LSTM cell with `orthogonal` recurrent kernels (the module docstring says why)."""


class MLP(nn.Module):
    """ReLU hidden layers, then a linear output layer."""

    hidden: Sequence[int]
    out: int

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for width in self.hidden:
            x = nn.relu(nn.Dense(width)(x))
        return nn.Dense(self.out)(x)


class AgentMLP(nn.Module):
    """One MLP per agent (params `[N, ...]`), or one shared by all when `shared`."""

    hidden: Sequence[int]
    out: int
    shared: bool = False

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        if self.shared:
            return MLP(self.hidden, self.out)(x)
        per_agent = nn.vmap(
            MLP,
            variable_axes={"params": 0},
            split_rngs={"params": True},
            in_axes=-2,
            out_axes=-2,
        )
        return per_agent(self.hidden, self.out)(x)
