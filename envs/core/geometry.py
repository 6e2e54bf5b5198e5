"""Geometry shared by environments and their scripted policies: assignments and gathers.

Who goes where is part of some tasks' dynamics (Swapping CN's swap targets; the
coming swarm tasks match agents to goal points every step) and of the scripted
reference policies (each agent heads for a landmark), so it lives here, once, rather
than in a policy module that the dynamics would have to import.

Arrays follow the trailing-batch layout of `envs.core.particles`: entities on the
leading axis, coordinates (where there are any) on the second, batch axes last:
`[N, 2, *B]` for positions, `[N, G, *B]` for costs or distances of N agents to G
points, `[N, *B]` for one index per agent.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax

from envs.core import particles


def greedy_assignment(dist: jax.Array) -> jax.Array:
    """Point index `[N, *B]` per agent: agents in index order take the nearest free point.
    `dist` is `[N, G, *B]` with G >= N. Cheap (N argmins) but not optimal: the scripted
    policies' choice, where ties and near-optimal are fine."""
    n, n_points = dist.shape[:2]
    taken = jnp.zeros(dist.shape[1:], bool)
    choice = []
    for i in range(n):  # N is static and small
        pick = jnp.argmin(jnp.where(taken, jnp.inf, dist[i]), axis=0)
        taken = taken | (particles.trailing(jnp.arange(n_points), taken.ndim) == pick[None])
        choice.append(pick)
    return jnp.stack(choice)


def hungarian_assignment(cost: jax.Array) -> jax.Array:
    """Point index `[N, *B]` per agent minimising the total cost, from costs `[N, G, *B]`
    with G >= N: every agent gets a different point (a permutation when G = N).

    The exact matching (optax's Hungarian algorithm, O(N^3) per environment), where
    the greedy choice can cost far more (agent 0 takes the point agent 1 needed).
    Under ties any of the optimal matchings may come out. Jittable and vmappable: the
    batch axes are flattened and mapped over, one matching per environment.
    """
    n, n_points = cost.shape[:2]
    batch_shape = cost.shape[2:]
    flat = cost.reshape((n, n_points, -1))  # [N, G, prod(B)]

    def one(matrix: jax.Array) -> jax.Array:  # [N, G] -> [N]
        rows, cols = optax.assignment.hungarian_algorithm(matrix)
        return jnp.zeros(n, jnp.int32).at[rows].set(cols.astype(jnp.int32))

    return jax.vmap(one, in_axes=2, out_axes=1)(flat).reshape((n,) + batch_shape)


def gather_points(points: jax.Array, index: jax.Array) -> jax.Array:
    """`points[index[i]]` for each i: points `[G, 2, *B]` and indices `[N, *B]` give `[N, 2, *B]`."""
    return jnp.take_along_axis(points, index[:, None], axis=0)


def gather_dist(dist: jax.Array, index: jax.Array) -> jax.Array:
    """`dist[i, index[i]]` for each i: distances `[N, G, *B]` and indices `[N, *B]` give `[N, *B]`."""
    return jnp.take_along_axis(dist, index[:, None], axis=1)[:, 0]


def unit(v: jax.Array) -> jax.Array:
    """Unit vectors `[M, 2, *B]` along axis 1 (a zero vector stays zero)."""
    norm = jnp.sqrt(jnp.sum(v * v, axis=1, keepdims=True))
    return v / jnp.maximum(norm, 1e-9)
