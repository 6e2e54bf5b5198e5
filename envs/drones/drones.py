"""The chapter 5 drone environment (thesis section 5.2, eqs. 5.1-5.3, tables 5.1 and 5.3),
and its six conditions.

N drones (4 by default) fly in a plane to one target each, under a wind drawn per episode,
with a battery that drains with hovering and with thrust. Drones and targets spawn
uniformly in [-4.5, 4.5]^2; there are no walls. The author's code
(emanuelepesce/unmanned-aerial-vehicles-marl-env) does not run as published, and its text
and code disagree; env-notes section 5 settles each point, and this module follows it:

- **Eq. 5.1, the dynamics**, are MPE's (`envs.core.particles`, mpe2's order: move with the
  old velocity, then damp and accelerate), with the wind added to the motion:
  p' = p + (v + w) dt, v' = (1 - damping) v + (F_action + F_contact) / m dt. The equation's
  "gamma v" is MPE's damping written as the kept fraction; the code, which the thesis's
  numbers come from, keeps 0.75 of the velocity (damping 0.25). Airborne drones collide
  with each other (MPE contact forces, size 0.07).
- **Eq. 5.2, the wind**: speed U(0, w_max) and direction U(0, 2 pi) per episode,
  w = speed (cos theta, sin theta) (east, north), constant over the episode.
- **The battery**: b' = max(b - (hover_drain + thrust_drain |F_action|) dt, 0), with
  |F_action| the force (5 for a full action). The code's rates (1e-3, 1e-2), not table 5.1's
  (alpha 10, beta 1, which would empty a full battery in one step); b0 = 1 (0.2 under Low
  battery). A full push costs 0.0051 a step: a full battery lasts 196 pushing steps, a low
  one 39.
- **Landing**: a drone within `landing_radius` (0.14) of its own target lands: it stops,
  stops colliding, gets reward 0 to the episode's end and is inactive (`info["active"]`,
  the learner's per-agent mask). Its target stops with it.
- **An empty battery**: the drone is immobile (its actions have no effect) and stops
  colliding, but keeps the reward -distance to its target every step (the code; reward
  0, the thesis's text, would pay drones to drain their batteries). It therefore stays
  *active* in the learner's sense: its penalty still counts, and the learner does not
  cut its return off where the battery ran out (an inactive agent's future is not
  bootstrapped, `marljax.losses.td_target`).
- **Eq. 5.3, the reward** of drone i: -|p_i - t_i| - phi #{j airborne: |p_i - p_j| < D_safe}
  while i is airborne, with phi = 50 and D_safe a parameter, default 0.14 (the code's
  collision distance; table 5.1's 0.1 is smaller than two drones' size). The episode
  ends after 75 steps, or when every drone has landed.
- **Moving targets**: each target moves by U(-target_step, target_step)^2 every step
  (0.3 in the code; 0, static, by default), kept inside the spawn square (a random walk
  would otherwise leave the arena in long runs).
- **The five actions** have the thesis's names and MPE's mapping: hover (no force), pitch
  up (+y), pitch down (-y), roll right (+x), roll left (-x); `continuous=True` gives 2-D
  forces in [-1, 1] instead.

The observation of drone i (section 5.2), `8 + 6 (N - 1)` wide, one layout for every
condition: its velocity (2), its battery (1), the wind's cos theta, sin theta and speed
(3), its own target relative to it (2), then for each other drone j in index order its
relative position (2), relative velocity (2), battery (1) and whether i sees it (1).
Under partial observability (`vision_radius` finite: 1.35, 15% of the arena's longest
side, the thesis's; the code's 1.0 and sentinel values are not followed) a drone beyond
the radius has zeros in its five columns and 0 in the last, and `info["visible"]` `[N, N]`
says which drones each one sees (itself included). The thesis's text keeps the seen drones'
velocities and batteries, which the code drops; we keep them, so that every condition has
the same observation and one policy runs in all six. The seen flag is a column rather
than a sentinel, so that "unseen" cannot be mistaken for "right here".

Metrics in `info` (one scalar per environment and step; `DRONE_METRICS` says how each
becomes an episode value): `targets_reached`, the drones landed (its maximum: targets
reached, table 5.4); `collisions`, the pairs of airborne drones closer than D_safe;
`battery_left`, the mean battery (at the episode's last step); `out_of_battery`, the drones
whose battery is empty (its maximum); `distance`, the mean distance of the drones to
their targets (mean over the episode).
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs.core import particles
from envs.core.environment import Circle, Environment, Metric, Scene, check, check_fields
from envs.navigation import scripted

#: The thesis's names (section 5.2) in MPE's index order (`particles.ACTION_NAMES`:
#: no-op, -x, +x, -y, +y).
ACTION_NAMES = ("hover", "roll left", "roll right", "pitch down", "pitch up")
#: One colour per drone, shared with its target (figure 5.1), cycled beyond six.
DRONE_COLORS = ((220, 50, 50), (40, 110, 220), (40, 170, 70), (230, 150, 20), (150, 70, 200), (30, 170, 180))
DRAWN_DRONE_SIZE = 0.15  # drawn larger than the 0.07 body, which is 3 pixels in a 9-unit arena
DRAWN_TARGET_SIZE = 0.2  # a dashed ring around the landing zone
#: The longest side of the arena times 15%: the thesis's vision radius (section 5.4).
PARTIAL_VISION = 1.35

DRONE_METRICS = {
    "targets_reached": Metric("max", "drones that reached their target", "# reached targets"),
    "collisions": Metric("sum", "pairs of airborne drones closer than d_safe", "# collisions"),
    "battery_left": Metric("last", "mean battery level at the episode's end", "Battery left"),
    "out_of_battery": Metric("max", "drones whose battery ran out", "# out of battery"),
    "distance": Metric("mean", "mean distance of the drones to their targets", "Distance"),
}


@struct.dataclass
class DroneParams:
    """Table 5.1 where env-notes section 5 does not say otherwise; every field is traced."""

    physics: particles.PhysicsParams = particles.PhysicsParams()
    max_steps: int = 75
    arena: float = 4.5  # drones and targets spawn in [-arena, arena]^2
    agent_size: float = 0.07
    landing_radius: float = 0.14
    d_safe: float = 0.14  # eq. 5.3's minimum safe distance
    collision_penalty: float = 50.0  # eq. 5.3's phi
    max_wind: float = 0.1  # eq. 5.2's w_max
    initial_battery: float = 1.0  # b0
    hover_drain: float = 1e-3  # alpha: battery per unit time while airborne
    thrust_drain: float = 1e-2  # beta: battery per unit time and unit force
    target_step: float = 0.0  # moving targets: U(-target_step, target_step)^2 per step
    vision_radius: float = float("inf")


@struct.dataclass
class DroneState:
    agent_pos: jax.Array  # [N, 2, *B]
    agent_vel: jax.Array  # [N, 2, *B]
    battery: jax.Array  # [N, *B]
    target: jax.Array  # [N, 2, *B]
    landed: jax.Array  # [N, *B] bool
    wind: jax.Array  # [2, *B], eq. 5.2's (w_e, w_n)
    time: jax.Array  # [*B] int32


def airborne(state: DroneState) -> jax.Array:
    """`[N, *B]`: drones still flying (not landed, battery left); only they move and collide."""
    return ~state.landed & (state.battery > 0)


@dataclasses.dataclass(frozen=True)
class Drones(Environment):
    """The drone environment; its conditions are the subclasses below (table 5.3)."""

    n_agents: int = 4
    continuous: bool = False
    params: DroneParams | None = None

    name: ClassVar[str] = "drones_normal"
    metrics: ClassVar = DRONE_METRICS
    table_metrics: ClassVar[tuple[str, ...]] = ("targets_reached",)  # table 5.4
    action_names: ClassVar[tuple[str, ...]] = ACTION_NAMES
    masks: ClassVar[tuple[str, ...]] = ("active", "visible")
    params_type: ClassVar[type] = DroneParams
    state_type: ClassVar[type] = DroneState
    #: As the navigation tasks: the pair interactions are unrolled (compile time grows as N^2).
    max_agents: ClassVar[int] = 32
    max_agents_reason: ClassVar[str] = "the N (N - 1) / 2 pair interactions are unrolled: compile time grows as N^2"
    param_defaults: ClassVar[dict] = {}

    @property
    def obs_dim(self) -> int:
        return 8 + 6 * (self.n_agents - 1)

    def validate(self, params: DroneParams) -> None:
        p, name = params, self.name
        check_fields(name, p)
        check(p.max_steps >= 1, f"{name}: max_steps (episode length) must be >= 1, got {p.max_steps}")
        for field in ("arena", "agent_size", "landing_radius", "initial_battery", "vision_radius"):
            check(getattr(p, field) > 0, f"{name}: {field} must be > 0, got {getattr(p, field)}")
        for field in ("d_safe", "collision_penalty", "max_wind", "hover_drain", "thrust_drain", "target_step"):
            check(getattr(p, field) >= 0, f"{name}: {field} must be >= 0, got {getattr(p, field)}")
        check(np.isfinite(p.arena), f"{name}: arena must be finite, got {p.arena}")
        particles.check_physics(name, p.physics)

    # --- dynamics ---------------------------------------------------------------------------
    def reset_env(self, key: jax.Array, params: DroneParams, batch_shape: tuple[int, ...]) -> tuple:
        n = self.n_agents
        key_spawn, key_wind = jax.random.split(key)
        spawn = jax.random.uniform(key_spawn, (2 * n, 2) + batch_shape, minval=-params.arena, maxval=params.arena)
        speed, direction = jax.random.uniform(key_wind, (2,) + batch_shape) * jnp.array([1.0, 2 * jnp.pi]).reshape(
            (2,) + (1,) * len(batch_shape)
        )
        speed = speed * params.max_wind  # eq. 5.2
        state = DroneState(
            agent_pos=spawn[:n],
            agent_vel=jnp.zeros((n, 2) + batch_shape),
            battery=jnp.full((n,) + batch_shape, params.initial_battery, jnp.float32),
            target=spawn[n:],
            landed=jnp.zeros((n,) + batch_shape, bool),
            wind=speed * jnp.stack([jnp.cos(direction), jnp.sin(direction)]),
            time=jnp.zeros(batch_shape, jnp.int32),
        )
        return self.observe(state, params), state

    def step_env(self, key: jax.Array, state: DroneState, actions: jax.Array, params: DroneParams) -> tuple:
        flying = airborne(state)
        thrust = particles.action_force(actions, params.physics.accel, self.continuous) * flying[:, None]
        contact = particles.contact_force(state.agent_pos, params.agent_size, params.physics, colliding=flying)
        pos, vel = particles.integrate(state.agent_pos, state.agent_vel, thrust + contact, params.physics)
        pos = jnp.where(flying[:, None], pos + state.wind[None] * params.physics.dt, state.agent_pos)  # eq. 5.1
        force = jnp.sqrt(jnp.sum(thrust * thrust, axis=1))
        drain = (params.hover_drain + params.thrust_drain * force) * params.physics.dt
        battery = jnp.where(flying, jnp.maximum(state.battery - drain, 0.0), state.battery)
        step = jax.random.uniform(key, state.target.shape, minval=-1.0, maxval=1.0) * params.target_step
        target = jnp.where(state.landed[:, None], state.target, jnp.clip(state.target + step, -params.arena, params.arena))
        distance = jnp.sqrt(jnp.sum((pos - target) ** 2, axis=1))  # [N, *B]
        landed = state.landed | (flying & (distance < params.landing_radius))
        moved = DroneState(
            agent_pos=pos,
            agent_vel=jnp.where((~landed & (battery > 0))[:, None], vel, 0.0),
            battery=battery,
            target=target,
            landed=landed,
            wind=state.wind,
            time=state.time + 1,
        )
        colliding = self.colliding(moved, params)  # [N, N, *B]
        penalty = params.collision_penalty * jnp.sum(colliding, axis=1)
        reward = jnp.where(state.landed, 0.0, -distance - penalty)  # eq. 5.3; 0 once landed
        info = {
            "active": ~landed,
            "visible": self.visible(moved, params),
            "targets_reached": jnp.sum(landed, axis=0),
            "collisions": jnp.sum(colliding, axis=(0, 1)) / 2,
            "battery_left": jnp.mean(battery, axis=0),
            "out_of_battery": jnp.sum(battery <= 0, axis=0),
            "distance": jnp.mean(distance, axis=0),
        }
        return self.observe(moved, params), moved, reward, jnp.all(landed, axis=0), info

    def colliding(self, state: DroneState, params: DroneParams) -> jax.Array:
        """`[N, N, *B]` bool: airborne pairs closer than d_safe (i != j)."""
        flying = airborne(state)
        close = particles.distances(state.agent_pos, state.agent_pos) < params.d_safe
        off_diagonal = particles.trailing(~np.eye(self.n_agents, dtype=bool), close.ndim)
        return close & off_diagonal & flying[:, None] & flying[None, :]

    def visible(self, state: DroneState, params: DroneParams) -> jax.Array:
        """`[N, N, *B]` bool: the drones each drone sees (itself always)."""
        seen = particles.distances(state.agent_pos, state.agent_pos) < params.vision_radius
        return seen | particles.trailing(np.eye(self.n_agents, dtype=bool), seen.ndim)

    def masks_of(self, state: DroneState, params: DroneParams | None = None) -> dict[str, jax.Array]:
        return {"active": ~state.landed, "visible": self.visible(state, self.resolve(params))}

    def observe(self, state: DroneState, params: DroneParams) -> jax.Array:
        """`[N, obs_dim, *B]` (the module docstring's layout)."""
        n, batch_shape = self.n_agents, state.time.shape
        others = particles.others(n)
        pairs = np.arange(n)[:, None] * n + others  # [N, N-1]: (i, its k-th other) in the flattened [N * N]
        seen = particles.take(self.visible(state, params).reshape((n * n,) + batch_shape), pairs)  # [N, N-1, *B]
        position = particles.take(state.agent_pos, others) - state.agent_pos[:, None]  # [N, N-1, 2, *B]
        velocity = particles.take(state.agent_vel, others) - state.agent_vel[:, None]
        battery = particles.take(state.battery, others)[:, :, None]  # [N, N-1, 1, *B]
        flag = seen[:, :, None].astype(jnp.float32)
        per_other = jnp.concatenate([position, velocity, battery], axis=2) * flag
        per_other = jnp.concatenate([per_other, flag], axis=2).reshape((n, 6 * (n - 1)) + batch_shape)
        speed = jnp.sqrt(jnp.sum(state.wind * state.wind, axis=0))
        direction = state.wind / jnp.maximum(speed, 1e-12)
        direction = jnp.where(speed > 0, direction, jnp.array([1.0, 0.0]).reshape((2,) + (1,) * len(batch_shape)))
        wind = jnp.broadcast_to(jnp.concatenate([direction, speed[None]])[None], (n, 3) + batch_shape)
        own = [state.agent_vel, state.battery[:, None], wind, state.target - state.agent_pos]
        return jnp.concatenate([*own, per_other], axis=1)

    # --- the reference policy ---------------------------------------------------------------
    def scripted_actions(self, state: DroneState, params: DroneParams | None = None) -> jax.Array:
        """Fly to the own target, brake and hold: MPE's exact steering (`scripted.steer`)
        with the wind folded into the velocity, so that the drift it adds is planned for."""
        params = self.resolve(params)
        return scripted.steer(state.agent_pos, state.agent_vel + state.wind[None], state.target, params.physics, self.continuous)

    # --- rendering --------------------------------------------------------------------------
    def agent_colors(self) -> list[tuple[int, int, int]]:
        return [DRONE_COLORS[i % len(DRONE_COLORS)] for i in range(self.n_agents)]

    def scene(self, state: DroneState, params: DroneParams | None = None) -> Scene:
        """Figure 5.1's picture: drones and their targets in one colour each, the wind as an
        arrow (its length the speed over max_wind) and the batteries as bars at the bottom."""
        params = self.resolve(params)
        colors = self.agent_colors()
        circles = [Circle(*t, DRAWN_TARGET_SIZE, c, dashed=True) for t, c in zip(np.asarray(state.target), colors)]
        circles += [Circle(*p, DRAWN_DRONE_SIZE, c) for p, c in zip(np.asarray(state.agent_pos), colors)]
        if np.isfinite(params.vision_radius):
            circles += [
                Circle(*p, float(params.vision_radius), c, dashed=True) for p, c in zip(np.asarray(state.agent_pos), colors)
            ]
        wind = np.asarray(state.wind)
        max_wind = float(params.max_wind)
        landed = int(np.sum(state.landed))
        return Scene(
            tuple(circles),
            f"t = {int(state.time)}, landed {landed}/{self.n_agents}, wind {np.hypot(*wind):.2f}",
            square=(-float(params.arena),) * 2 + (float(params.arena),) * 2,
            arrow=tuple(wind / max_wind) if max_wind > 0 else (0.0, 0.0),
            bars=tuple((float(b / params.initial_battery), c) for b, c in zip(np.asarray(state.battery), colors)),
        )


# --- the six conditions (env-notes section 5; the thesis's table 5.3 contradicts its text) ----
@dataclasses.dataclass(frozen=True)
class PartialObservability(Drones):
    name: ClassVar[str] = "drones_partial"
    param_defaults: ClassVar[dict] = {"vision_radius": PARTIAL_VISION}


@dataclasses.dataclass(frozen=True)
class StrongWind(Drones):
    name: ClassVar[str] = "drones_wind"
    param_defaults: ClassVar[dict] = {"max_wind": 1.0}


@dataclasses.dataclass(frozen=True)
class LowBattery(Drones):
    name: ClassVar[str] = "drones_low_battery"
    param_defaults: ClassVar[dict] = {"initial_battery": 0.2}


@dataclasses.dataclass(frozen=True)
class MovingTargets(Drones):
    name: ClassVar[str] = "drones_moving"
    param_defaults: ClassVar[dict] = {"target_step": 0.3}


@dataclasses.dataclass(frozen=True)
class ExtremeConditions(Drones):
    name: ClassVar[str] = "drones_extreme"
    param_defaults: ClassVar[dict] = {
        "max_wind": 1.0,
        "initial_battery": 0.2,
        "vision_radius": PARTIAL_VISION,
        "target_step": 0.3,
    }


CONDITIONS = (Drones, PartialObservability, StrongWind, LowBattery, MovingTargets, ExtremeConditions)
