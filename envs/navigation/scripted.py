"""Building blocks of the scripted reference policies of the navigation tasks.

The policies see the full state (they are references, not learners): they assign
agents to landmarks, pick way points, and steer with the exact inverse of the MPE
dynamics. Arrays follow the trailing-batch layout of `envs.core.particles`; the
assignments and gathers they share with the dynamics are in `envs.core.geometry`.
"""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np

from envs.core import geometry, particles

#: Top speed a scripted agent aims for: the terminal speed of MPE under a held action.
MAX_SPEED = 2.0
#: Distance from a landmark at which agents wait for their partners.
STAGE_RADIUS = 0.35
#: All two-step sequences of discrete actions.
_SEQUENCES = np.array(list(itertools.product(range(len(particles.ACTION_NAMES)), repeat=2)), np.int32)


def stage_point(landmark: jax.Array, direction: jax.Array) -> jax.Array:
    """The waiting point at STAGE_RADIUS from `landmark`, along `direction`."""
    return landmark + STAGE_RADIUS * geometry.unit(direction)


def steer(pos: jax.Array, vel: jax.Array, target: jax.Array, physics: particles.PhysicsParams, continuous: bool) -> jax.Array:
    """Actions that bring each agent to rest at `target`, by the MPE dynamics (contacts ignored).

    A particle with velocity v after a step coasts v dt / damping further before it
    stops. Continuous: the action whose next velocity makes that rest point the target
    (speed capped at MAX_SPEED). Discrete: one push moves the rest point by a fixed
    step along an axis, too coarse to stop at any point, so the first action of the
    best of the 25 two-step sequences is taken, scored by the squared distance to the
    target of the next two positions and of the rest point after them.
    """
    dt, keep = physics.dt, 1.0 - physics.damping
    push = physics.accel * dt / physics.mass  # velocity change per unit action
    if continuous:
        desired = (target - pos - vel * dt) * physics.damping / dt
        speed = jnp.sqrt(jnp.sum(desired * desired, axis=1, keepdims=True))
        desired = desired * jnp.minimum(1.0, MAX_SPEED / jnp.maximum(speed, 1e-9))
        return jnp.clip((desired - keep * vel) / push, -1.0, 1.0)
    first, second = (particles.trailing(jnp.asarray(particles.DIRECTIONS[_SEQUENCES[:, k]]), pos.ndim)[:, None] for k in (0, 1))
    pos1, vel1 = pos + vel * dt, keep * vel + push * first  # [25, N, 2, *B]
    pos2, vel2 = pos1 + vel1 * dt, keep * vel1 + push * second
    pos3 = pos2 + vel2 * dt
    rest = pos3 + vel2 * dt * keep / physics.damping
    cost = sum(jnp.sum((p - target) ** 2, axis=2) for p in (pos2, pos3, rest))  # [25, N, *B]
    return jnp.asarray(_SEQUENCES[:, 0])[jnp.argmin(cost, axis=0)]


def assigned_landmarks(landmark_pos: jax.Array, landmark_dist: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Greedy landmark of each agent `[N, *B]`, its position `[N, 2, *B]` and distance `[N, *B]`."""
    assignment = geometry.greedy_assignment(landmark_dist)
    return assignment, geometry.gather_points(landmark_pos, assignment), geometry.gather_dist(landmark_dist, assignment)


def together(landmark: jax.Array, dist: jax.Array, approach: jax.Array) -> jax.Array:
    """Way points `[N, 2, *B]` for arriving at the same time: wait at the stage point along
    `approach` until every agent is within reach of its landmark, then all go in."""
    ready = jnp.all(dist < STAGE_RADIUS + 0.05, axis=0)
    return jnp.where(ready, landmark, stage_point(landmark, approach))
