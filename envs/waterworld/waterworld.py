"""SISL Waterworld (thesis section 3.3.1, env-notes section 3) in pure JAX.

Pursuers (the agents) swim in the unit square [0, 1]^2 with one circular obstacle,
food targets and poison targets that drift at constant speed and bounce off the walls
and the obstacle. A food target is *captured* when `n_coop` pursuers (2, the thesis
setting) touch it in the same step; touching it with fewer is an *encounter*. Touching
poison costs a penalty. Captured food and touched poison respawn at once, at a random
free position. Constants are PettingZoo's `waterworld_v4` code defaults (the last
version before Waterworld left PettingZoo in 1.26): 5 food (radius 2 r), 10 poison
(radius 0.75 r), pursuer radius r = 0.015, obstacle radius 0.1 at the centre, 30 range
sensors of range 0.2, thrust up to 0.5, speed up to 0.2 per axis, food and poison
speed up to 0.1 per axis, frame time 1/15 (PettingZoo's FPS). Episodes last 1000 steps
(thesis section 3.4.2; PettingZoo's default is 500).

Actions: continuous only, `[N, 2]` in [-1, 1] per axis. As in PettingZoo the action is
scaled by `max_accel`, capped to norm `max_accel`, and *added to the velocity* (a
velocity change per step, not an acceleration times dt), which is then clipped to
[-max_speed, max_speed] per axis. There is no drag: a pursuer coasts.

Observation of pursuer i, 8 K + 2 values for K sensors (242 for K = 30), PettingZoo
v4's layout, blocks of K (one value per sensor, sensor k at angle 2 pi k / K):

    obstacle distance | wall distance | food distance | food speed |
    poison distance | poison speed | other-pursuer distance | other-pursuer speed |
    touching food | touched poison

A distance is where the ray first meets the nearest sensed circle (a ray-circle
intersection; 0 if the pursuer is inside it), divided by `sensor_range`; 1 where the
ray meets nothing within range. Each kind is sensed on its own: nothing hides anything
(not the obstacle either), as in PettingZoo. A speed is the sensed object's velocity
relative to the pursuer, projected on the ray (positive: moving away, the negative of a
closing speed), divided by the object's top speed plus the pursuer's (PettingZoo's
normalisation, so speeds lie in [-sqrt 2, sqrt 2]); 0 where nothing is sensed. The wall
distance is measured from the pursuer's centre to the wall. The flags: touching some
food now, touched some poison this step.

Reward of pursuer i, before mixing: `food_reward` (10) for each food it captures (every
touching pursuer of a capture is paid), `encounter_reward` (0.01) for each food it
touches without a capture, `-poison_penalty` (1) for each poison it touches, and
`-thrust_penalty * |thrust|` (0.5, with the thrust after scaling, so at most 0.25 a
step). Then `local_ratio * r_i + (1 - local_ratio) * mean_j r_j`; local_ratio 1 (per
agent rewards, PettingZoo's default). Episodes never terminate; they end at max_steps.

Physics, our own (PettingZoo uses pymunk): each step every body moves by v dt, then is
mirrored back into the square if it crossed a wall (its centre closer to the wall than
its radius) with that velocity component reversed, then pushed out of the obstacle by
its penetration depth along the normal, the normal velocity component reflected if it
was moving in. Collisions are elastic (pymunk: elasticity 0.999 at the walls, 1 at the
obstacle). There is no continuous collision detection: a body moves at most 0.019 a
step, under every radius of the obstacle and far under the walls' reach. Pursuers,
food and poison pass through each other, as in PettingZoo's collision handlers.

Where this differs from PettingZoo's v4 (envs/README.md gives the reasons): the physics
above; one obstacle, whose position and radius are params; the true ray-circle entry
distance instead of the projection of the object's centre on the ray; with one pursuer
the pursuer block reads "nothing sensed" (1, then 0) instead of zeros; a capture is
decided per step, n_coop pursuers touching in the same step, all of them paid, the food
respawning at once (pymunk's begin/separate callbacks count contacts, pay the pursuer
that completes the count and the one that leaves first, and respawn the food when it
leaves); encounters are paid only on steps without a capture (PettingZoo pays them on
every step of contact); n_coop 2 by default (the thesis; PettingZoo's default is 1);
food and poison (re)spawn clear of the obstacle by their diameter and farther than
`spawn_clearance` (0.1) from every pursuer (PettingZoo only avoids the obstacle, so
poison can respawn onto a pursuer), and every body spawns inside the walls (PettingZoo
spawns anywhere in the square and lets pymunk push bodies in).

Metrics in `info`, per step: `food`, food targets captured, and `poison`, pursuer-poison
touches (a poison touched by two pursuers at once counts twice, as it is paid twice);
summed over the episode they are table 3.1's "# food targets" and "# poison targets".
The scripted reference policy is in `envs.waterworld.scripted`.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs.core import particles
from envs.core.environment import Circle, Environment, Metric, Scene, check, check_fields
from envs.navigation.cooperative_navigation import AGENT_COLORS
from envs.waterworld import scripted

FOOD_COLOR = (40, 170, 60)
POISON_COLOR = (215, 45, 45)
OBSTACLE_COLOR = (120, 130, 140)

#: Candidate positions drawn per (re)spawn; the first free one is taken, the last if none is.
#: With the defaults a candidate is blocked with probability ~0.14, so all 8 are with ~1.5e-7
#: (with 10 pursuers ~6e-4). 16 candidates ran a third slower: the random draw is half the step.
SPAWN_CANDIDATES = 8
#: Values of each sensor in the observation: obstacle, wall, then distance and speed of
#: food, poison and the other pursuers.
SENSOR_FEATURES = 8

WATERWORLD_METRICS = {
    "food": Metric("sum", "food targets captured (n_coop pursuers touching one in the same step)", "# food targets"),
    "poison": Metric("sum", "pursuer-poison touches", "# poison targets"),
}


@struct.dataclass
class WaterworldParams:
    max_steps: int = 1000
    n_coop: int = 2  # pursuers that must touch a food target in the same step to capture it
    dt: float = 1.0 / 15.0  # frame time: PettingZoo steps pymunk by 1 / FPS, FPS = 15
    agent_size: float = 0.015  # pursuer radius (PettingZoo's `radius`)
    food_size: float = 0.03  # 2 r
    poison_size: float = 0.01125  # 0.75 r
    obstacle_size: float = 0.1  # obstacle radius
    obstacle_x: float = 0.5
    obstacle_y: float = 0.5
    sensor_range: float = 0.2
    max_accel: float = 0.5  # largest velocity change per step (norm)
    max_speed: float = 0.2  # per axis
    food_speed: float = 0.1  # per axis, drawn uniformly in [-food_speed, food_speed]
    poison_speed: float = 0.1
    food_reward: float = 10.0
    encounter_reward: float = 0.01
    poison_penalty: float = 1.0  # PettingZoo's poison_reward = -1
    thrust_penalty: float = 0.5  # PettingZoo's thrust_penalty = -0.5
    local_ratio: float = 1.0
    spawn_clearance: float = 0.1  # least distance from a (re)spawned food or poison to every pursuer


@struct.dataclass
class WaterworldState:
    agent_pos: jax.Array  # [N, 2, *B] pursuers
    agent_vel: jax.Array  # [N, 2, *B]
    food_pos: jax.Array  # [F, 2, *B]
    food_vel: jax.Array  # [F, 2, *B]
    poison_pos: jax.Array  # [P, 2, *B]
    poison_vel: jax.Array  # [P, 2, *B]
    time: jax.Array  # [*B] int32
    food_caught: jax.Array  # [*B] int32: food targets captured so far this episode
    poison_touched: jax.Array  # [*B] int32: poison touches so far this episode


def _norm(v: jax.Array, axis: int) -> jax.Array:
    return jnp.sqrt(jnp.sum(v * v, axis=axis))


def reflect(pos: jax.Array, vel: jax.Array, radius: jax.Array, obstacle: jax.Array, obstacle_size: jax.Array) -> tuple:
    """Bodies `[M, 2, *B]` of one `radius` after a move: mirrored back inside the walls (the
    velocity component reversed), then pushed out of the obstacle `[1, 2, *B]` by their
    penetration depth, the normal velocity component reflected if they were moving in."""
    low, high = radius, 1.0 - radius
    below, above = pos < low, pos > high
    pos = jnp.where(below, 2.0 * low - pos, jnp.where(above, 2.0 * high - pos, pos))
    vel = jnp.where(below, jnp.abs(vel), jnp.where(above, -jnp.abs(vel), vel))
    delta = pos - obstacle
    dist = _norm(delta, axis=1)[:, None]  # [M, 1, *B]
    reach = obstacle_size + radius
    inside = dist < reach
    x_axis = particles.trailing(jnp.array([1.0, 0.0]), pos.ndim - 1)
    normal = jnp.where(dist > 1e-12, delta / jnp.maximum(dist, 1e-12), x_axis)
    pos = jnp.where(inside, obstacle + normal * (2.0 * reach - dist), pos)
    inward = jnp.sum(vel * normal, axis=1, keepdims=True)
    vel = jnp.where(inside & (inward < 0), vel - 2.0 * inward * normal, vel)
    return jnp.clip(pos, low, high), vel  # a safety net for an obstacle next to a wall


def spawn(uniform: jax.Array, radius: jax.Array, obstacle: jax.Array, params: WaterworldParams, pursuers=None) -> jax.Array:
    """Positions `[M, 2, *B]` from candidates `uniform` `[M, C, 2, *B]` in [0, 1): each body takes
    its first candidate inside the walls, clear of the obstacle by its diameter (PettingZoo's
    rule) and, with `pursuers` `[N, 2, *B]`, farther than spawn_clearance from each of them."""
    candidates = radius + (1.0 - 2.0 * radius) * uniform
    free = _norm(candidates - obstacle[:, None], axis=2) > params.obstacle_size + 2.0 * radius  # [M, C, *B]
    if pursuers is not None:
        gaps = _norm(candidates[:, :, None] - pursuers[None, None], axis=3)  # [M, C, N, *B]
        free = free & jnp.all(gaps > params.spawn_clearance, axis=2)
    n_candidates = uniform.shape[1]
    pick = jnp.where(jnp.any(free, axis=1), jnp.argmax(free, axis=1), n_candidates - 1)  # [M, *B]
    chosen = particles.trailing(jnp.arange(n_candidates), free.ndim - 1) == pick[:, None]  # one-hot: a select, not a gather
    return jnp.sum(jnp.where(chosen[:, :, None], candidates, 0.0), axis=1)


@dataclasses.dataclass(frozen=True)
class Waterworld(Environment):
    """Waterworld with any number of pursuers, food and poison targets and sensors."""

    action_kinds: ClassVar[tuple[str, ...]] = ("continuous",)
    action_kinds_reason: ClassVar[str] = " (a 2-D thrust in [-1, 1] per pursuer, as in PettingZoo)"
    n_agents: int = 2
    continuous: bool = True  # continuous actions only: False is refused
    n_food: int = 5
    n_poison: int = 10
    n_sensors: int = 30
    params: WaterworldParams | None = None  # defaults of this instance; None: the class defaults

    name: ClassVar[str] = "waterworld"
    metrics: ClassVar = WATERWORLD_METRICS
    table_metrics: ClassVar[tuple[str, ...]] = ("food", "poison")  # table 3.1
    params_type: ClassVar[type] = WaterworldParams
    state_type: ClassVar[type] = WaterworldState
    param_defaults: ClassVar[dict] = {}
    #: The step is vectorised over pursuers (it compiled in under 5 s at 128), but the
    #: scripted policy unrolls one team per pursuer and the learners' centralised critics
    #: grow as N^2 (N critics of N observations of 242); 64 is a bound, not a measured limit.
    max_agents: ClassVar[int] = 64
    max_agents_reason: ClassVar[str] = "the scripted policy unrolls a loop over pursuers"
    counts: ClassVar[tuple[str, ...]] = ("n_food", "n_poison", "n_sensors")

    # --- configuration ----------------------------------------------------------------
    @property
    def obs_dim(self) -> int:
        return SENSOR_FEATURES * self.n_sensors + 2

    def validate(self, params: WaterworldParams) -> None:
        p, name = params, self.name
        check_fields(name, p)
        check(p.max_steps >= 1, f"{name}: max_steps (episode length) must be >= 1, got {p.max_steps}")
        check(
            (p.n_coop >= 1) & (p.n_coop <= self.n_agents),
            f"{name}: n_coop (pursuers needed to capture a food target) must be in 1..n_agents = 1..{self.n_agents},"
            f" got {p.n_coop}",
        )
        check(p.dt > 0, f"{name}: dt must be > 0, got {p.dt}")
        for field in ("agent_size", "food_size", "poison_size", "obstacle_size"):
            value = getattr(p, field)
            check((value > 0) & (value < 0.5), f"{name}: {field} (a radius in the unit square) must be in (0, 0.5), got {value}")
        for field in ("obstacle_x", "obstacle_y"):
            value = getattr(p, field)
            check((value >= 0) & (value <= 1), f"{name}: {field} must be in [0, 1] (the arena is the unit square), got {value}")
        check(p.sensor_range > 0, f"{name}: sensor_range must be > 0, got {p.sensor_range}")
        check(p.max_accel > 0, f"{name}: max_accel must be > 0, got {p.max_accel}")
        check(p.max_speed > 0, f"{name}: max_speed must be > 0, got {p.max_speed}")
        for field in ("food_speed", "poison_speed", "spawn_clearance"):
            value = getattr(p, field)
            check(value >= 0, f"{name}: {field} must be >= 0, got {value}")
        for field in ("food_reward", "encounter_reward", "poison_penalty", "thrust_penalty"):
            value = getattr(p, field)
            check(value >= 0, f"{name}: {field} must be >= 0 (penalties are subtracted), got {value}")
        check((p.local_ratio >= 0) & (p.local_ratio <= 1), f"{name}: local_ratio must be in [0, 1], got {p.local_ratio}")

    # --- dynamics -----------------------------------------------------------------------
    def obstacle(self, params: WaterworldParams, batch_shape: tuple[int, ...]) -> jax.Array:
        """The obstacle's centre `[1, 2, *B]`."""
        coords = [jnp.broadcast_to(jnp.asarray(c, jnp.float32), batch_shape) for c in (params.obstacle_x, params.obstacle_y)]
        return jnp.stack(coords)[None]

    # reset_env and step_env are hundreds of small operations: called eagerly (outside any jit)
    # they would be dispatched one by one, 8 s for a first reset; so each is one compiled
    # function, cached on the static configuration (under an outer jit it is inlined as usual).
    def reset_env(self, key: jax.Array, params: WaterworldParams, batch_shape: tuple[int, ...]) -> tuple:
        return _compiled_reset(self.static(), key, params, batch_shape)

    def step_env(self, key: jax.Array, state: WaterworldState, actions: jax.Array, params: WaterworldParams) -> tuple:
        return _compiled_step(self.static(), key, state, actions, params)

    def static(self) -> Waterworld:
        """This environment without its default params (which may hold arrays): what decides
        shapes, hashable, the static argument of the compiled functions. Copied, not rebuilt:
        the class defaults need not be valid for it (n_coop 2 with one pursuer)."""
        if self.params is None:
            return self
        bare = copy.copy(self)
        object.__setattr__(bare, "params", None)
        return bare

    def start(self, key: jax.Array, params: WaterworldParams, batch_shape: tuple[int, ...]) -> tuple:
        """The first observation and state of an episode (compiled by `reset_env`)."""
        n, f, c = self.n_agents, self.n_food, SPAWN_CANDIDATES
        obstacle = self.obstacle(params, batch_shape)
        # One draw for everything (each random call is a loop of its own on the CPU):
        # spawn candidates, and in the last slot the food and poison velocities.
        u = jax.random.uniform(key, (n + f + self.n_poison, c + 1, 2) + batch_shape)
        agent_pos = spawn(u[:n, :c], params.agent_size, obstacle, params)
        food_pos = spawn(u[n : n + f, :c], params.food_size, obstacle, params, agent_pos)
        poison_pos = spawn(u[n + f :, :c], params.poison_size, obstacle, params, agent_pos)
        zero = jnp.zeros(batch_shape, jnp.int32)
        state = WaterworldState(
            agent_pos=agent_pos,
            agent_vel=jnp.zeros_like(agent_pos),
            food_pos=food_pos,
            food_vel=(2.0 * u[n : n + f, c] - 1.0) * params.food_speed,
            poison_pos=poison_pos,
            poison_vel=(2.0 * u[n + f :, c] - 1.0) * params.poison_speed,
            time=zero,
            food_caught=zero,
            poison_touched=zero,
        )
        touch_food, touch_poison = self.touches(state, params)
        return self.observe(state, jnp.any(touch_food, axis=1), jnp.any(touch_poison, axis=1), params), state

    def thrust(self, actions: jax.Array, params: WaterworldParams) -> jax.Array:
        """Velocity change `[N, 2, *B]`: actions in [-1, 1] scaled by max_accel, norm capped at max_accel."""
        thrust = jnp.clip(actions, -1.0, 1.0) * params.max_accel
        norm = _norm(thrust, axis=1)[:, None]
        return thrust * jnp.minimum(1.0, params.max_accel / jnp.maximum(norm, 1e-12))

    def touches(self, state: WaterworldState, params: WaterworldParams) -> tuple[jax.Array, jax.Array]:
        """Which pursuer touches which food `[N, F, *B]` and which poison `[N, P, *B]`."""
        touch_food = particles.distances(state.agent_pos, state.food_pos) < params.agent_size + params.food_size
        touch_poison = particles.distances(state.agent_pos, state.poison_pos) < params.agent_size + params.poison_size
        return touch_food, touch_poison

    def transition(self, key: jax.Array, state: WaterworldState, actions: jax.Array, params: WaterworldParams) -> tuple:
        batch_shape = state.time.shape
        obstacle = self.obstacle(params, batch_shape)
        thrust = self.thrust(actions, params)
        vel = jnp.clip(state.agent_vel + thrust, -params.max_speed, params.max_speed)

        def move(pos, vel, radius):
            return reflect(pos + vel * params.dt, vel, radius, obstacle, params.obstacle_size)

        agent_pos, agent_vel = move(state.agent_pos, vel, params.agent_size)
        food_pos, food_vel = move(state.food_pos, state.food_vel, params.food_size)
        poison_pos, poison_vel = move(state.poison_pos, state.poison_vel, params.poison_size)
        moved = state.replace(
            agent_pos=agent_pos, agent_vel=agent_vel, food_pos=food_pos, food_vel=food_vel,
            poison_pos=poison_pos, poison_vel=poison_vel, time=state.time + 1,
        )  # fmt: skip

        touch_food, touch_poison = self.touches(moved, params)
        captured = jnp.sum(touch_food, axis=0) >= params.n_coop  # [F, *B]
        poisoned = jnp.any(touch_poison, axis=0)  # [P, *B]
        caught = touch_food & captured[None]
        reward = (
            params.food_reward * jnp.sum(caught, axis=1)
            + params.encounter_reward * jnp.sum(touch_food & ~captured[None], axis=1)
            - params.poison_penalty * jnp.sum(touch_poison, axis=1)
            - params.thrust_penalty * _norm(thrust, axis=1)
        )
        reward = params.local_ratio * reward + (1.0 - params.local_ratio) * jnp.mean(reward, axis=0, keepdims=True)

        # Captured food and touched poison respawn at a free position with a new velocity.
        f, c = self.n_food, SPAWN_CANDIDATES
        u = jax.random.uniform(key, (f + self.n_poison, c + 1, 2) + batch_shape)
        new_food = spawn(u[:f, :c], params.food_size, obstacle, params, agent_pos)
        new_poison = spawn(u[f:, :c], params.poison_size, obstacle, params, agent_pos)
        n_caught = jnp.sum(captured, axis=0).astype(jnp.int32)
        n_poisoned = jnp.sum(touch_poison, axis=(0, 1)).astype(jnp.int32)
        moved = moved.replace(
            food_pos=jnp.where(captured[:, None], new_food, food_pos),
            food_vel=jnp.where(captured[:, None], (2.0 * u[:f, c] - 1.0) * params.food_speed, food_vel),
            poison_pos=jnp.where(poisoned[:, None], new_poison, poison_pos),
            poison_vel=jnp.where(poisoned[:, None], (2.0 * u[f:, c] - 1.0) * params.poison_speed, poison_vel),
            food_caught=state.food_caught + n_caught,
            poison_touched=state.poison_touched + n_poisoned,
        )
        obs = self.observe(moved, jnp.any(touch_food, axis=1), jnp.any(touch_poison, axis=1), params)
        info = {"food": n_caught, "poison": n_poisoned}
        return obs, moved, reward, jnp.zeros(batch_shape, bool), info

    # --- sensors ------------------------------------------------------------------------
    def sensor_directions(self, ndim: int) -> tuple[np.ndarray, np.ndarray]:
        """cos and sin of the K sensor angles 2 pi k / K, shaped `[1, K]` plus `ndim - 2` unit axes."""
        angles = np.linspace(0.0, 2.0 * np.pi, self.n_sensors, endpoint=False)
        shape = (1, self.n_sensors) + (1,) * (ndim - 2)
        return np.cos(angles).astype(np.float32).reshape(shape), np.sin(angles).astype(np.float32).reshape(shape)

    def ray_distances(self, origin: jax.Array, centres: jax.Array, radius: jax.Array, sensor_range: jax.Array) -> jax.Array:
        """Distance along each sensor ray of each pursuer `[N, 2, *B]` to where the ray enters
        each circle `[J, 2, *B]` of `radius` (0 from inside it): `[N, K, J, *B]`, inf where the
        ray misses it within sensor_range. The ray-circle intersection, for all at once."""
        delta = centres[None] - origin[:, None]  # [N, J, 2, *B]
        dx, dy = delta[:, None, :, 0], delta[:, None, :, 1]  # [N, 1, J, *B]
        cos, sin = self.sensor_directions(dx.ndim)  # [1, K, 1, ...]
        along = dx * cos + dy * sin  # [N, K, J, *B]: the centre's projection on the ray
        off2 = dx * dx + dy * dy - along * along  # squared distance of the centre from the ray's line
        half = jnp.sqrt(jnp.maximum(radius * radius - off2, 0.0))  # half the chord
        entry, exit_ = along - half, along + half
        seen = (off2 <= radius * radius) & (exit_ >= 0.0) & (entry <= sensor_range)
        return jnp.where(seen, jnp.maximum(entry, 0.0), jnp.inf)

    def ray_speeds(self, pursuer_vel: jax.Array, object_vel: jax.Array) -> jax.Array:
        """Each object's velocity relative to each pursuer, projected on each ray: `[N, K, J, *B]`."""
        relative = object_vel[None] - pursuer_vel[:, None]  # [N, J, 2, *B]
        cos, sin = self.sensor_directions(relative.ndim)
        return relative[:, None, :, 0] * cos + relative[:, None, :, 1] * sin

    def readings(self, dist: jax.Array, params: WaterworldParams, speed=None, top_speed=None) -> list[jax.Array]:
        """Per ray `[N, K, *B]`: the nearest sensed object's distance over sensor_range (1 if none)
        and, with `speed`, its speed along the ray over (top_speed + max_speed) (0 if none)."""
        nearest = jnp.min(dist, axis=2)
        seen = jnp.isfinite(nearest)
        out = [jnp.where(seen, nearest / params.sensor_range, 1.0)]
        if speed is not None:
            n_objects = dist.shape[2]
            objects = jnp.arange(n_objects).reshape((1, 1, n_objects) + (1,) * (dist.ndim - 3))
            which = objects == jnp.argmin(dist, axis=2)[:, :, None]  # one-hot: a select, not a gather
            picked = jnp.sum(jnp.where(which, speed, 0.0), axis=2)
            out.append(jnp.where(seen, picked / (top_speed + params.max_speed), 0.0))
        return out

    def wall_readings(self, pos: jax.Array, params: WaterworldParams) -> jax.Array:
        """Distance along each ray from each pursuer's centre to the walls, over sensor_range,
        capped at 1: `[N, K, *B]`."""
        cos, sin = self.sensor_directions(pos.ndim)  # [1, K, ...]

        def to_wall(p, c):  # along one axis: to the wall the ray heads for (inf if parallel)
            moving = np.abs(c) > 1e-6
            wall = (c > 0).astype(np.float32)
            return jnp.where(moving, (wall - p) / np.where(moving, c, 1.0), jnp.inf)

        t = jnp.minimum(to_wall(pos[:, 0:1], cos), to_wall(pos[:, 1:2], sin))
        return jnp.minimum(t, params.sensor_range) / params.sensor_range

    def observe(self, state: WaterworldState, touching_food: jax.Array, touched_poison: jax.Array, params) -> jax.Array:
        """`[N, 8 K + 2, *B]` in PettingZoo v4's order (module docstring); the flags are `[N, *B]`.
        One ray cast for every circle (obstacle, food, poison, pursuers), then each kind's nearest."""
        pos, vel, n = state.agent_pos, state.agent_vel, self.n_agents
        batch_shape = state.time.shape
        kinds = (  # (centres, velocities, radius, top speed)
            (self.obstacle(params, batch_shape), None, params.obstacle_size, None),
            (state.food_pos, state.food_vel, params.food_size, params.food_speed),
            (state.poison_pos, state.poison_vel, params.poison_size, params.poison_speed),
            (pos, vel, params.agent_size, params.max_speed),
        )
        centres = jnp.concatenate([k[0] for k in kinds])  # [J, 2, *B]
        radii = jnp.concatenate([jnp.broadcast_to(k[2], (k[0].shape[0],) + batch_shape) for k in kinds])  # [J, *B]
        velocities = jnp.concatenate([jnp.zeros_like(kinds[0][0]), state.food_vel, state.poison_vel, vel])
        dist = self.ray_distances(pos, centres, radii, params.sensor_range)  # [N, K, J, *B]
        speed = self.ray_speeds(vel, velocities)
        itself = np.eye(n, dtype=bool).reshape((n, 1, n) + (1,) * len(batch_shape))
        features, start = [], 0
        for i, (points, _, _, top_speed) in enumerate(kinds):
            end = start + points.shape[0]
            part = dist[:, :, start:end]
            if i == len(kinds) - 1:
                part = jnp.where(itself, jnp.inf, part)  # a pursuer does not sense itself
            if i == 0:  # the obstacle, then the walls: distances only
                features += [*self.readings(part, params), self.wall_readings(pos, params)]
            else:
                features += self.readings(part, params, speed[:, :, start:end], top_speed)
            start = end
        flags = [touching_food[:, None].astype(pos.dtype), touched_poison[:, None].astype(pos.dtype)]
        return jnp.concatenate(features + flags, axis=1)

    def scripted_actions(self, state: WaterworldState, params: WaterworldParams | None = None) -> jax.Array:
        """Reference policy (`envs.waterworld.scripted`): teams of n_coop pursuers go to one food
        target together, matching its drift, and steer clear of poison and the obstacle."""
        params = self.resolve(params)
        return scripted.actions(state, self.obstacle(params, state.time.shape), params)

    # --- rendering ----------------------------------------------------------------------
    def scene(self, state: WaterworldState, params: WaterworldParams | None = None) -> Scene:
        params = self.resolve(params)
        colors = [AGENT_COLORS[i % len(AGENT_COLORS)] for i in range(self.n_agents)]
        circles = [Circle(float(params.obstacle_x), float(params.obstacle_y), float(params.obstacle_size), OBSTACLE_COLOR)]
        circles += [Circle(*p, float(params.food_size), FOOD_COLOR) for p in np.asarray(state.food_pos)]
        circles += [Circle(*p, float(params.poison_size), POISON_COLOR) for p in np.asarray(state.poison_pos)]
        agents = np.asarray(state.agent_pos)
        circles += [Circle(*p, float(params.sensor_range), color, dashed=True) for p, color in zip(agents, colors)]
        circles += [Circle(*p, float(params.agent_size), color) for p, color in zip(agents, colors)]
        caption = f"t = {int(state.time)}   food {int(state.food_caught)}   poison {int(state.poison_touched)}"
        return Scene(tuple(circles), caption, square=(0.0, 0.0, 1.0, 1.0), walled=True)


@functools.partial(jax.jit, static_argnums=(0, 3))
def _compiled_reset(env: Waterworld, key: jax.Array, params: WaterworldParams, batch_shape: tuple[int, ...]) -> tuple:
    return env.start(key, params, batch_shape)


@functools.partial(jax.jit, static_argnums=0)
def _compiled_step(env: Waterworld, key: jax.Array, state: WaterworldState, actions: jax.Array, params: WaterworldParams):
    return env.transition(key, state, actions, params)
