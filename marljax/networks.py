"""Flax modules over the whole agent axis: `[..., N, D] -> [..., N, out]`.

Parameter sharing is one switch: shared parameters are one network applied to every
agent's row, whatever the number of rows; independent parameters carry a leading agent axis
(`nn.vmap` over the agent axis, its size read from the input at `init`), so that N networks
train as one batched computation.
"""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import jax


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
