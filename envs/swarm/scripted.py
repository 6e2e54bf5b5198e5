"""Scripted reference policies of the swarm tasks (they see the full state).

Formation and Line: every agent heads for the goal point the task's Hungarian matching
gives it. Pack: the leaders head for the landmark and each member for its nearest
leader, so the pack gathers where the leaders go. Steering is the navigation tasks'
exact inverse of the MPE dynamics (`envs.navigation.scripted.steer`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from envs.core import geometry, particles
from envs.navigation.scripted import steer


def to_goals(state, targets: jax.Array, physics: particles.PhysicsParams, continuous: bool) -> jax.Array:
    """Actions that bring each agent to rest at its target `[N, 2, *B]`."""
    return steer(state.agent_pos, state.agent_vel, targets, physics, continuous)


def follow_leaders(agent_pos: jax.Array, landmark: jax.Array, n_leaders: int) -> jax.Array:
    """Targets `[N, 2, *B]`: the landmark `[2, *B]` for the first `n_leaders` agents, the
    nearest leader's position for the others."""
    leaders = agent_pos[:n_leaders]
    nearest = jnp.argmin(particles.distances(agent_pos[n_leaders:], leaders), axis=1)  # [M, *B]
    members = geometry.gather_points(leaders, nearest)
    return jnp.concatenate([jnp.broadcast_to(landmark[None], leaders.shape), members])
