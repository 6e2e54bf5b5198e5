"""Cooperative Navigation (thesis section 3.3.1) and its partially observable version.

N agents (size 0.15, colliding) and N landmarks (size 0.05, not colliding), all
spawned uniformly in [-1, 1]^2; each agent should occupy a landmark while avoiding
the others. This is `mpe2.simple_spread_v4` step for step (mpe2 1.2; the same step as 1.1's
simple_spread_v3; env-notes section 2; tests/test_mpe2_parity.py):

- observation of agent i: own velocity (2), own position (2), landmark positions
  relative to i (2N), other agents' positions relative to i (2(N-1)), the other
  agents' communication channels (2(N-1), always zero: the agents are silent). 18 for
  N = 3. mpe2's layout is kept, zeros included, so observations match it exactly.
- reward of agent i: (1 - local_ratio) G + local_ratio L_i, with the global term
  G = -sum over landmarks of the nearest agent's distance and the local term
  L_i = -(number of other agents colliding with i); local_ratio 0.5 as in mpe2.
  Agents collide when their centres are closer than the sum of their sizes.

Partial observability (PO CN, `vision_radius` finite; 0.6 in the thesis author's
scenario, env-notes section 2): a landmark or another agent at distance >=
vision_radius is replaced in the observation by `unseen_value` in both coordinates;
the default -1 cannot be a visible coordinate (validation requires |unseen_value| >=
vision_radius), so the policy can tell "unseen" from "here". In the reward, a nearest
distance >= vision_radius counts as `unseen_distance` (1, the author's scenario)
instead of its true value.

Metrics in `info`, per step (the episode reduction is in `NAVIGATION_METRICS`):
`distance` is the sum over landmarks of the nearest agent's distance (mpe2's
`min_dists`; for CN and PO CN the "average distance" of tables 3.1 to 3.3 is its mean
over the episode);
`collisions` counts colliding pairs (each pair once; mpe2's benchmark counts it once
per agent); `occupied` counts landmarks with an agent within `occupy_radius`; a step
is a `sync_occupation` when every landmark is occupied and a `not_sync_occupation`
when some but not all are; `distance_travelled` is the path length of all agents.

Episodes last 100 steps (thesis section 3.4.2; mpe2 and JaxMARL use 25).

The variants of `envs.navigation.coordination` reuse this class: they add a task
state, change the reward, and append task features to the observation.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs.core import particles
from envs.core.environment import Circle, Environment, Metric, Scene, check, check_fields
from envs.core.geometry import gather_points, greedy_assignment
from envs.navigation import scripted

#: Agents in blues and purples, one colour each (cycled), so that a GIF shows who goes where.
AGENT_COLORS = ((89, 89, 217), (150, 70, 200), (40, 140, 210), (110, 60, 140), (70, 180, 190), (180, 100, 230))
LANDMARK_COLOR = (64, 64, 64)
OCCUPIED_COLOR = (40, 160, 70)

NAVIGATION_METRICS = {
    "distance": Metric("mean", "sum over landmarks of the nearest agent's distance", "Average distance"),
    "collisions": Metric("sum", "colliding pairs of agents", "# collisions"),
    "occupied": Metric("mean", "landmarks with an agent within occupy_radius", "Occupied landmarks"),
    "sync_occupation": Metric("sum", "steps with every landmark occupied", "# sync occup."),
    "not_sync_occupation": Metric("sum", "steps with some but not all landmarks occupied", "# not sync occup."),
    "distance_travelled": Metric("sum", "path length of all agents", "Distance travelled"),
}


@struct.dataclass
class NavigationParams:
    physics: particles.PhysicsParams = particles.PhysicsParams()
    max_steps: int = 100
    agent_size: float = 0.15
    landmark_size: float = 0.05
    occupy_radius: float = 0.1
    local_ratio: float = 0.5
    vision_radius: float = float("inf")
    unseen_value: float = -1.0
    unseen_distance: float = 1.0


@struct.dataclass
class NavigationState:
    agent_pos: jax.Array  # [N, 2, *B]
    agent_vel: jax.Array  # [N, 2, *B]
    landmark_pos: jax.Array  # [N, 2, *B]
    time: jax.Array  # [*B] int32
    task: Any = ()  # the variants' task state


class Geometry(NamedTuple):
    """Distances after a move, computed once and shared by reward, metrics and observation."""

    landmark_dist: jax.Array  # [N agents, N landmarks, *B]
    pair_dist: jax.Array  # [P, *B], pairs i < j
    nearest: jax.Array  # [N landmarks, *B]: distance of the nearest agent
    occupied: jax.Array  # [N landmarks, *B] bool
    n_occupied: jax.Array  # [*B]
    collisions: jax.Array  # [N, *B]: other agents colliding with each agent


#: Candidate positions drawn per landmark when landmarks must be spread apart.
SPREAD_CANDIDATES = 16


def spread(candidates: jax.Array, min_distance: jax.Array) -> jax.Array:
    """Landmarks `[L, 2, *B]` from candidates `[L, K, 2, *B]`: each takes its first candidate
    at least `min_distance` from the landmarks before it (its last one if none is: with 16
    candidates, 2 landmarks and a distance of 0.3 that happens with probability ~1e-19;
    with 6 landmarks, under 1e-6 per landmark)."""
    chosen = [candidates[0, 0]]
    for i in range(1, candidates.shape[0]):
        gaps = jnp.stack([jnp.sqrt(jnp.sum((candidates[i] - p[None]) ** 2, axis=1)) for p in chosen])  # [i, K, *B]
        far = jnp.all(gaps >= min_distance, axis=0)  # [K, *B]
        pick = jnp.where(jnp.any(far, axis=0), jnp.argmax(far, axis=0), candidates.shape[1] - 1)
        chosen.append(jnp.take_along_axis(candidates[i], pick[None, None], axis=0)[0])
    return jnp.stack(chosen)


@dataclasses.dataclass(frozen=True)
class CooperativeNavigation(Environment):
    """Cooperative Navigation with any number of agents; PO CN when vision_radius is finite."""

    n_agents: int = 3
    continuous: bool = False
    params: NavigationParams | None = None  # defaults of this instance; None: the class defaults

    name: ClassVar[str] = "cn"
    metrics: ClassVar = NAVIGATION_METRICS
    table_metrics: ClassVar[tuple[str, ...]] = ("distance", "collisions")  # table 3.1
    params_type: ClassVar[type] = NavigationParams
    state_type: ClassVar[type] = NavigationState
    param_defaults: ClassVar[dict] = {}  # where this task's defaults differ from params_type's
    #: Pair interactions are sums of unrolled slices (fast to run, slow to compile): on the
    #: 2-core CPU the step of 10 environments compiled in 3 s at N = 8, 16 s at 32 and 157 s
    #: at 64, and a training run compiles it several times; 32 keeps that within a minute or two.
    max_agents: ClassVar[int] = 32
    max_agents_reason: ClassVar[str] = "the N (N - 1) / 2 pair interactions are unrolled: compile time grows as N^2"
    action_names: ClassVar[tuple[str, ...]] = particles.ACTION_NAMES
    task_obs_dim: ClassVar[int] = 0
    #: mpe2's communication channels of the other agents (2 (N - 1) columns, always zero:
    #: the agents are silent), kept so that observations equal mpe2's.
    comm_channels: ClassVar[bool] = True
    landmark_color: ClassVar[tuple[int, int, int]] = LANDMARK_COLOR  # a free landmark; green when occupied
    spread_landmarks: ClassVar[bool] = False  # mpe2's spawn: landmarks may fall on top of each other

    # --- configuration ----------------------------------------------------------------
    @property
    def n_landmarks(self) -> int:
        return self.n_agents

    @property
    def obs_dim(self) -> int:
        per_other = 4 if self.comm_channels else 2
        return 4 + 2 * self.n_landmarks + per_other * (self.n_agents - 1) + self.task_obs_dim

    def validate(self, params: NavigationParams) -> None:
        p, name = params, self.name
        check_fields(name, p)
        check(p.max_steps >= 1, f"{name}: max_steps (episode length) must be >= 1, got {p.max_steps}")
        check(p.agent_size > 0, f"{name}: agent_size must be > 0, got {p.agent_size}")
        check(p.landmark_size > 0, f"{name}: landmark_size must be > 0, got {p.landmark_size}")
        check(p.occupy_radius > 0, f"{name}: occupy_radius must be > 0, got {p.occupy_radius}")
        check(0 <= p.local_ratio <= 1, f"{name}: local_ratio must be in [0, 1], got {p.local_ratio}")
        check(p.vision_radius > 0, f"{name}: vision_radius must be > 0 (inf for full observability), got {p.vision_radius}")
        check(
            np.isinf(p.vision_radius) | (np.abs(p.unseen_value) >= p.vision_radius),
            f"{name}: unseen_value ({p.unseen_value}) must lie outside the visible range (-vision_radius, vision_radius)"
            f" = ({-p.vision_radius}, {p.vision_radius}), or it could be mistaken for a seen position",
        )
        particles.check_physics(name, p.physics)

    # --- dynamics -----------------------------------------------------------------------
    def reset_env(self, key: jax.Array, params: NavigationParams, batch_shape: tuple[int, ...]) -> tuple:
        # One draw for everything: each random call is a loop of its own on the CPU.
        candidates = SPREAD_CANDIDATES if self.spread_landmarks else 1
        shape = (self.n_agents + self.n_landmarks * candidates, 2) + batch_shape
        spawn = jax.random.uniform(key, shape, minval=-1.0, maxval=1.0)
        agent_pos = spawn[: self.n_agents]
        landmark_pos = spawn[self.n_agents :].reshape((self.n_landmarks, candidates, 2) + batch_shape)
        state = NavigationState(
            agent_pos=agent_pos,
            agent_vel=jnp.zeros_like(agent_pos),
            landmark_pos=spread(landmark_pos, 2.0 * params.agent_size) if self.spread_landmarks else landmark_pos[:, 0],
            time=jnp.zeros(batch_shape, jnp.int32),
        )
        state = state.replace(task=self.reset_task(state))
        return self.observe(state, self.geometry(state, params), params), state

    def step_env(self, key: jax.Array, state: NavigationState, actions: jax.Array, params: NavigationParams) -> tuple:
        pos, vel = particles.world_step(
            state.agent_pos, state.agent_vel, actions, params.agent_size, params.physics, self.continuous
        )
        moved = state.replace(agent_pos=pos, agent_vel=vel, time=state.time + 1)
        geom = self.geometry(moved, params)
        task, reward, terminated, task_info = self.task_step(state, moved, geom, params)
        moved = moved.replace(task=task)
        info = {**self.navigation_info(state, moved, geom), **task_info}
        return self.observe(moved, geom, params), moved, reward, terminated, info

    def geometry(self, state: NavigationState, params: NavigationParams) -> Geometry:
        landmark_dist = particles.distances(state.agent_pos, state.landmark_pos)
        nearest = jnp.min(landmark_dist, axis=0)
        _, pair_dist = particles.pair_deltas(state.agent_pos)
        colliding = (pair_dist < 2.0 * params.agent_size).astype(nearest.dtype)
        occupied = nearest < params.occupy_radius
        return Geometry(
            landmark_dist=landmark_dist,
            pair_dist=pair_dist,
            nearest=nearest,
            occupied=occupied,
            n_occupied=jnp.sum(occupied, axis=0),
            collisions=particles.per_entity(colliding, self.n_agents),
        )

    def navigation_info(self, before: NavigationState, after: NavigationState, geom: Geometry) -> dict:
        step = after.agent_pos - before.agent_pos
        n_occupied = geom.n_occupied
        return {
            "distance": jnp.sum(geom.nearest, axis=0),
            "collisions": jnp.sum(geom.collisions, axis=0) / 2,
            "occupied": n_occupied,
            "sync_occupation": n_occupied == self.n_landmarks,
            "not_sync_occupation": (n_occupied > 0) & (n_occupied < self.n_landmarks),
            "distance_travelled": jnp.sum(jnp.sqrt(jnp.sum(step * step, axis=1)), axis=0),
        }

    def observe(self, state: NavigationState, geom: Geometry, params: NavigationParams) -> jax.Array:
        """`[N, obs_dim, *B]` in mpe2's order, out-of-vision entities replaced by unseen_value."""
        n, batch_shape = self.n_agents, state.time.shape
        landmarks = state.landmark_pos[None] - state.agent_pos[:, None]  # [N, L, 2, *B]
        landmarks = jnp.where((geom.landmark_dist < params.vision_radius)[:, :, None], landmarks, params.unseen_value)
        others = particles.take(state.agent_pos, particles.others(n)) - state.agent_pos[:, None]  # [N, N-1, 2, *B]
        seen = particles.take(geom.pair_dist, particles.pair_index_of_others(n)) < params.vision_radius
        others = jnp.where(seen[:, :, None], others, params.unseen_value)
        parts = [
            state.agent_vel,
            state.agent_pos,
            landmarks.reshape((n, 2 * self.n_landmarks) + batch_shape),
            others.reshape((n, 2 * (n - 1)) + batch_shape),
        ]
        if self.comm_channels:
            parts.append(jnp.zeros((n, 2 * (n - 1)) + batch_shape, state.agent_pos.dtype))
        if self.task_obs_dim:
            parts.append(self.task_features(state, geom, params))
        return jnp.concatenate(parts, axis=1)

    # --- the task: Cooperative Navigation itself; the variants override these ----------
    def reset_task(self, state: NavigationState) -> Any:
        """The variants' task state at the start of an episode (deterministic)."""
        return ()

    def task_step(self, before: NavigationState, after: NavigationState, geom: Geometry, params: NavigationParams) -> tuple:
        """(task state, reward [N, *B], terminated [*B], extra info) after a move."""
        seen = jnp.where(geom.nearest < params.vision_radius, geom.nearest, params.unseen_distance)
        global_reward = -jnp.sum(seen, axis=0)
        reward = (1.0 - params.local_ratio) * global_reward[None] - params.local_ratio * geom.collisions
        return after.task, reward, jnp.zeros(after.time.shape, bool), {}

    def task_features(self, state: NavigationState, geom: Geometry, params: NavigationParams) -> jax.Array:
        """Extra observation columns `[N, task_obs_dim, *B]` of the variants."""
        raise NotImplementedError

    def scripted_actions(self, state: NavigationState, params: NavigationParams | None = None) -> jax.Array:
        """Reference policy: each agent (in index order) heads for the nearest free landmark."""
        params = self.resolve(params)
        geom = self.geometry(state, params)
        target = gather_points(state.landmark_pos, greedy_assignment(geom.landmark_dist))
        return scripted.steer(state.agent_pos, state.agent_vel, target, params.physics, self.continuous)

    # --- rendering ----------------------------------------------------------------------
    def scene(self, state: NavigationState, params: NavigationParams | None = None) -> Scene:
        params = self.resolve(params)
        agents, landmarks = np.asarray(state.agent_pos), np.asarray(state.landmark_pos)
        occupied = np.asarray(self.geometry(state, params).occupied)
        colors = [AGENT_COLORS[i % len(AGENT_COLORS)] for i in range(self.n_agents)]
        circles = [Circle(*agent, float(params.agent_size), color) for agent, color in zip(agents, colors)]
        if np.isfinite(params.vision_radius):
            circles += [Circle(*agent, float(params.vision_radius), color, dashed=True) for agent, color in zip(agents, colors)]
        marks = [
            Circle(*landmark, float(params.landmark_size), OCCUPIED_COLOR if held else self.landmark_color)
            for landmark, held in zip(landmarks, occupied)
        ]
        # The smaller kind is drawn on top, so that an agent on its landmark hides neither
        # (CN: landmarks of 0.05 over agents of 0.15); at equal sizes the agents.
        circles = circles + marks if params.landmark_size < params.agent_size else marks + circles
        circles += self.task_circles(state, params, colors)
        return Scene(tuple(circles), f"t = {int(state.time)}" + self.task_caption(state, params))

    def task_circles(self, state: NavigationState, params: NavigationParams, colors: list) -> list[Circle]:
        """Extra marks of the variants (swap targets)."""
        return []

    def task_caption(self, state: NavigationState, params: NavigationParams) -> str:
        return ""


@dataclasses.dataclass(frozen=True)
class PartiallyObservableCN(CooperativeNavigation):
    """PO CN as in the thesis author's scenario: two agents, vision radius 0.6."""

    n_agents: int = 2
    name: ClassVar[str] = "po_cn"
    param_defaults: ClassVar[dict] = {"vision_radius": 0.6}
