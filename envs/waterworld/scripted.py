"""Scripted reference policy of Waterworld: teams of `n_coop` pursuers go to one food
target together and steer clear of poison and the obstacle.

Like the navigation tasks' policies it sees the full state (it is a reference, not a
learner). Pursuers form teams of n_coop in index order (left-over pursuers join the
last team); teams in order take the untaken food target whose farthest member is
nearest, so that the team arrives together. Each pursuer aims for a velocity that
matches the target's drift and closes the gap over `PURSUIT_TIME`, capped at the top
speed; poison within `POISON_AVOID` of its surface pushes it away, and near the
obstacle the part of the velocity that points into it is turned along its surface.
The thrust is the velocity change that gets there (the dynamics add the thrust to the
velocity), so a pursuer that already moves as it should pays no thrust penalty.
Arrays follow the trailing-batch layout of `envs.core.particles`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from envs.core import particles
from envs.core.geometry import gather_points, unit

#: Where a pursuer aims, from its food target's centre, in food radii.
AIM_OFFSET = 0.5
#: Seconds over which a pursuer closes its distance to its food target.
PURSUIT_TIME = 0.3
#: Poison closer than this to a pursuer's surface pushes it away.
POISON_AVOID = 0.06
#: Distance from the obstacle's surface within which a pursuer slides around it.
OBSTACLE_MARGIN = 0.03


def team_targets(food_dist: jax.Array, n_coop: jax.Array) -> jax.Array:
    """Food index `[N, *B]` of each pursuer, from distances `[N, F, *B]` (module docstring).
    `n_coop` may be traced (a scalar or one per environment): teams are masks, not shapes."""
    n, n_food = food_dist.shape[:2]
    batch_shape = food_dist.shape[2:]
    n_teams = jnp.maximum(n // n_coop, 1)
    index = particles.trailing(jnp.arange(n), 1 + len(batch_shape))
    team = jnp.broadcast_to(jnp.minimum(index // n_coop, n_teams - 1), (n,) + batch_shape)
    foods = particles.trailing(jnp.arange(n_food), 1 + len(batch_shape))
    taken = jnp.zeros((n_food,) + batch_shape, bool)
    target = jnp.zeros((n,) + batch_shape, jnp.int32)
    for g in range(n):  # at most n teams (n_coop = 1); N is static and small
        member = team == g  # [N, *B]
        cost = jnp.max(jnp.where(member[:, None], food_dist, -jnp.inf), axis=0)  # farthest member, [F, *B]
        cost = jnp.where(taken & ~jnp.all(taken, axis=0), jnp.inf, cost)  # more teams than food: share
        pick = jnp.argmin(cost, axis=0).astype(jnp.int32)
        taken = taken | ((foods == pick[None]) & jnp.any(member, axis=0)[None])
        target = jnp.where(member, pick[None], target)
    return target


def cap(v: jax.Array, speed: jax.Array) -> jax.Array:
    """`v` `[..., 2, *B]` (axis 1) scaled down to norm `speed` where longer."""
    norm = jnp.sqrt(jnp.sum(v * v, axis=1, keepdims=True))
    return v * jnp.minimum(1.0, speed / jnp.maximum(norm, 1e-9))


def actions(state, obstacle: jax.Array, params) -> jax.Array:
    """Thrust `[N, 2, *B]` in [-1, 1] for a Waterworld state; `obstacle` is its centre `[1, 2, *B]`."""
    pos, vel = state.agent_pos, state.agent_vel
    target = team_targets(particles.distances(pos, state.food_pos), params.n_coop)
    food, food_vel = gather_points(state.food_pos, target), gather_points(state.food_vel, target)
    # Each pursuer aims beside the food's centre, on its own side (pursuer i at angle 2 pi i / N),
    # still well within touching distance, so that team mates do not sit on top of each other.
    n = pos.shape[0]
    angles = 2.0 * np.pi * np.arange(n) / n
    side = particles.trailing(jnp.asarray(np.stack([np.cos(angles), np.sin(angles)], axis=1), jnp.float32), pos.ndim)
    aim = food + AIM_OFFSET * params.food_size * side
    desired = cap(food_vel + (aim - pos) / PURSUIT_TIME, params.max_speed)

    # Poison: a push away from each poison near the pursuer, stronger the nearer it is.
    away = pos[:, None] - state.poison_pos[None]  # [N, P, 2, *B]
    dist = jnp.sqrt(jnp.sum(away * away, axis=2, keepdims=True))
    gap = dist - params.agent_size - params.poison_size
    push = jnp.clip(1.0 - gap / POISON_AVOID, 0.0, 1.0) * away / jnp.maximum(dist, 1e-9)
    desired = cap(desired + 2.0 * params.max_speed * jnp.sum(push, axis=1), params.max_speed)

    # Obstacle: near its surface, turn the velocity that points into it along the surface.
    normal = unit(pos - obstacle)
    gap = jnp.sqrt(jnp.sum((pos - obstacle) ** 2, axis=1, keepdims=True)) - params.obstacle_size - params.agent_size
    inward = jnp.sum(desired * normal, axis=1, keepdims=True)
    tangent = desired - inward * normal
    turn = jnp.stack([-normal[:, 1], normal[:, 0]], axis=1)  # a quarter turn: slide this way if heading straight in
    tangent = unit(tangent + 1e-3 * params.max_speed * turn) * jnp.sqrt(jnp.sum(desired * desired, axis=1, keepdims=True))
    desired = jnp.where((gap < OBSTACLE_MARGIN) & (inward < 0), tangent, desired)

    return jnp.clip((desired - vel) / params.max_accel, -1.0, 1.0)
