"""Particle-world physics of the multi-agent particle environment (MPE).

This module is the one place where the physics lives. It follows `mpe2`, Farama's
maintained port of openai/multiagent-particle-envs (`_mpe_utils/core.py`), constant
for constant and in the same integration order, so that a step-by-step parity test
against the installable package is possible (tests/test_mpe2_parity.py):

    p' = p + v dt                                  (position first, with the old velocity)
    v' = v (1 - damping) + (F_action + F_contact) / m dt

The openai original damps and adds the force before moving (p' = p + v' dt); mpe2,
PettingZoo and JaxMARL move first. We follow mpe2.

Contact force on every colliding pair (a, b), with delta = p_a - p_b, d = |delta|,
d_min = r_a + r_b and margin k:

    penetration = k softplus(-(d - d_min) / k),   F = c penetration delta / d,

+F on a and -F on b. Two deviations from mpe2: d is floored at 1e-12, so two
particles at exactly the same point feel no force instead of producing NaN; and the
colliding particles of one call share one radius (every MPE task of the thesis has
equal-sized colliders).

Layout: entities on the leading axis, coordinates on the second, any further axes
are batch axes: `[E, 2]` for one environment, `[E, 2, B]` for B environments in
structure-of-arrays form. Every function here is written for that shape, so the
same code steps one environment (and can be `jax.vmap`-ed) or steps a whole batch
with the batch axis innermost, where XLA vectorises the loop over environments.
"""

from __future__ import annotations

import functools
import itertools

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs.core.environment import check

#: Discrete MPE actions, in index order, and the unit force of each: no-op, -x, +x, -y, +y.
ACTION_NAMES = ("no-op", "left", "right", "down", "up")
DIRECTIONS = np.array([[0, 0], [-1, 0], [1, 0], [0, -1], [0, 1]], dtype=np.float32)


@struct.dataclass
class PhysicsParams:
    """MPE constants (env-notes section 1). Traced, so they can be vmapped over."""

    dt: float = 0.1
    damping: float = 0.25
    contact_force: float = 100.0
    contact_margin: float = 1e-3
    accel: float = 5.0  # action sensitivity: force = accel * unit action
    mass: float = 1.0


def trailing(x: jax.Array | np.ndarray, ndim: int) -> jax.Array | np.ndarray:
    """Appends singleton axes to `x` until it has `ndim` axes (for trailing batch axes)."""
    return x.reshape(x.shape + (1,) * (ndim - x.ndim))


def action_force(actions: jax.Array, accel: jax.Array, continuous: bool) -> jax.Array:
    """Force from actions: discrete `[N, *B]` in 0..4, or continuous `[N, 2, *B]` in [-1, 1].

    Continuous actions are a 2-D force per agent, clipped to [-1, 1] per axis; mpe2's
    5-wide continuous vector `a` maps onto it as (a[2] - a[1], a[4] - a[3]).
    """
    if continuous:
        unit = jnp.clip(actions, -1.0, 1.0)
    else:
        # Comparisons instead of a table lookup: they fuse into the surrounding loop.
        ux = (actions == 2).astype(jnp.float32) - (actions == 1)
        uy = (actions == 4).astype(jnp.float32) - (actions == 3)
        unit = jnp.stack([ux, uy], axis=1)
    return accel * unit


@functools.cache
def pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Static indices (first, second) of the n (n - 1) / 2 unordered pairs i < j."""
    if n < 2:
        return np.zeros(0, np.int32), np.zeros(0, np.int32)
    first, second = map(np.array, zip(*itertools.combinations(range(n), 2)))
    return first.astype(np.int32), second.astype(np.int32)


@functools.cache
def others(n: int) -> np.ndarray:
    """`[n, n - 1]`: for each i, the other indices in increasing order."""
    return np.array([[j for j in range(n) if j != i] for i in range(n)], np.int32).reshape(n, n - 1)


def take(x: jax.Array, index: np.ndarray) -> jax.Array:
    """`x[index]` for a static integer array `index`, built from slices.

    XLA keeps a gather with constant indices as a gather, which does not fuse with
    its neighbours on the CPU; slices and stacks do (twice the speed of the step)."""
    rows = [x[int(i)] for i in np.ravel(index)]
    return jnp.stack(rows).reshape(np.shape(index) + x.shape[1:]) if rows else jnp.zeros(np.shape(index) + x.shape[1:], x.dtype)


def pair_deltas(pos: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Offsets p_i - p_j `[P, 2, *B]` and distances `[P, *B]` of all pairs i < j."""
    first, second = pairs(pos.shape[0])
    delta = take(pos, first) - take(pos, second)
    return delta, jnp.sqrt(jnp.sum(delta * delta, axis=1))


def per_entity(pair_values: jax.Array, n: int, signed: bool = False) -> jax.Array:
    """Sums pair values `[P, ...]` onto their members `[n, ...]` (with -value on the second
    member when `signed`, as for equal and opposite forces). Written as explicit sums of
    slices, which XLA fuses; a gather followed by a reduction ran at half the speed."""
    first, second = pairs(n)
    totals = []
    for i in range(n):
        terms = [pair_values[p] for p in np.flatnonzero(first == i)]
        terms += [-pair_values[p] if signed else pair_values[p] for p in np.flatnonzero(second == i)]
        totals.append(sum(terms) if terms else jnp.zeros(pair_values.shape[1:], pair_values.dtype))
    return jnp.stack(totals)


@functools.cache
def pair_index_of_others(n: int) -> np.ndarray:
    """`[n, n - 1]`: for each i and each other j (in index order), the index of pair {i, j}."""
    index = {pair: p for p, pair in enumerate(zip(*pairs(n)))}
    return np.array([[index[min(i, j), max(i, j)] for j in row] for i, row in enumerate(others(n))], np.int32).reshape(n, n - 1)


def contact_force(pos: jax.Array, radius: jax.Array, params: PhysicsParams, colliding: jax.Array | None = None) -> jax.Array:
    """Softplus contact force `[E, 2, *B]` on each of E equal-sized colliding particles;
    with `colliding` (`[E, *B]` bool), only between pairs of particles that both collide
    (drones that landed or ran empty stop colliding)."""
    delta, dist = pair_deltas(pos)
    dist = jnp.maximum(dist, 1e-12)
    k = params.contact_margin
    penetration = k * jax.nn.softplus(-(dist - 2.0 * radius) / k)
    magnitude = params.contact_force * penetration / dist
    if colliding is not None:
        first, second = pairs(pos.shape[0])
        magnitude = magnitude * (take(colliding, first) & take(colliding, second))
    return per_entity(magnitude[:, None] * delta, pos.shape[0], signed=True)


def integrate(pos: jax.Array, vel: jax.Array, force: jax.Array, params: PhysicsParams) -> tuple[jax.Array, jax.Array]:
    """One MPE step in mpe2's order: move with the old velocity, then damp and accelerate."""
    new_pos = pos + vel * params.dt
    new_vel = vel * (1.0 - params.damping) + force / params.mass * params.dt
    return new_pos, new_vel


def world_step(
    pos: jax.Array, vel: jax.Array, actions: jax.Array, radius: jax.Array, params: PhysicsParams, continuous: bool
) -> tuple[jax.Array, jax.Array]:
    """Advances colliding particles of equal `radius` by one step under `actions`."""
    force = action_force(actions, params.accel, continuous) + contact_force(pos, radius, params)
    return integrate(pos, vel, force, params)


def distances(a: jax.Array, b: jax.Array) -> jax.Array:
    """Distances `[A, C, *B]` between every point of `a` `[A, 2, *B]` and of `b` `[C, 2, *B]`."""
    delta = a[:, None] - b[None, :]
    return jnp.sqrt(jnp.sum(delta * delta, axis=2))


def check_physics(name: str, physics: PhysicsParams) -> None:
    """Raises ValueError, saying what is allowed, for out-of-range MPE constants."""
    check(physics.dt > 0, f"{name}: dt must be > 0, got {physics.dt}")
    check(0 <= physics.damping < 1, f"{name}: damping must be in [0, 1), got {physics.damping}")
    check(physics.contact_force >= 0, f"{name}: contact_force must be >= 0, got {physics.contact_force}")
    check(physics.contact_margin > 0, f"{name}: contact_margin must be > 0, got {physics.contact_margin}")
    check(physics.accel > 0, f"{name}: accel must be > 0, got {physics.accel}")
    check(physics.mass > 0, f"{name}: mass must be > 0, got {physics.mass}")
