"""Synchronous, Sequential and Swapping Cooperative Navigation (thesis section 3.3.1).

No public code exists for these three tasks; the thesis gives one paragraph each.
These are the project's definitions. All three keep Cooperative Navigation's world
(N agents, N landmarks, MPE physics, 100-step episodes, two agents by default as in
the thesis) and its metrics, and add a phase index to `info["phase"]` (the phase bar
of figures 3.3 and 3.4). A landmark is *occupied* when its nearest agent is within
`occupy_radius` (0.1, mpe2's capture radius). Rewards are shared by the team, minus
`collision_penalty` per other agent an agent collides with, as in CN's local term.

Sync CN: "occupy the landmarks exactly at the same time ... penalised when the
landmarks are not occupied at the same time". Per step: `+sync_bonus` when every
landmark is occupied, `-not_sync_penalty` when some but not all are, and
`-distance_weight * distance` (CN's global term) to guide the approach. Phase: 0 no
landmark occupied, 1 some, 2 all. The task is Markov as it stands; no extra
observation.

Sequential CN: "occupy landmarks sequentially and avoid to reach them
simultaneously ... occupying the landmarks at the same time is penalised". A
landmark is *visited* when it becomes occupied while no other landmark is; each
visit pays `completion_bonus` once; every step with two or more landmarks occupied
costs `simultaneous_penalty`; shaping is `-distance_weight` times the distance
from the nearest agent to the nearest unvisited landmark. The episode terminates
when every landmark has been visited. Phase: number of landmarks visited. Because
the reward depends on which landmarks were visited, each agent observes the
visited mask (N extra columns), which keeps the task Markov for feed-forward
learners.

Swapping CN: "reach the landmarks and occupy them at same time. Then, they need to
swap their landmarks and repeat the same process". Phase 0 ends when every landmark
is occupied at once; each agent's new target is then the landmark after the one it
held (nearest), in index order: for two agents, the other's. Phase 1 ends when every
agent is within `occupy_radius` of its target at once, and the episode terminates.
Each phase end pays `completion_bonus`; a step in which some but not all of the
current phase's targets are held costs `not_sync_penalty`; shaping is
`-distance_weight` times the distance still to cover (CN's global term in phase 0,
the sum of distances to the swap targets in phase 1). Phase: 0, 1, 2 (done). Each
agent observes a phase-1 flag and its target's relative position (3 columns),
without which the target would have to be remembered.

Every task ships a scripted reference policy (`scripted_actions`): agents wait at
`scripted.STAGE_RADIUS` from their landmarks until their partners are ready, and
Swapping CN's agents approach their swap targets from the side so as not to meet
head on. tests/test_scripted.py checks each beats a random policy clearly.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import jax
import jax.numpy as jnp
from flax import struct

from envs.core import particles
from envs.core.environment import Metric, check
from envs.navigation import scripted
from envs.navigation.cooperative_navigation import (
    NAVIGATION_METRICS,
    CooperativeNavigation,
    Geometry,
    NavigationParams,
    NavigationState,
)

PHASE_METRIC = {"phase": Metric("max", "phase index reached")}


@struct.dataclass
class CoordinationParams(NavigationParams):
    distance_weight: float = 1.0
    collision_penalty: float = 1.0


@dataclasses.dataclass(frozen=True)
class _Coordination(CooperativeNavigation):
    """Shared configuration of the three coordination variants."""

    n_agents: int = 2
    min_agents: ClassVar[int] = 2
    metrics: ClassVar = {**NAVIGATION_METRICS, **PHASE_METRIC}

    def validate(self, params: CoordinationParams) -> None:
        super().validate(params)
        for field in dataclasses.fields(params):
            if field.name.endswith(("_bonus", "_penalty", "_weight")):
                value = getattr(params, field.name)
                check(value >= 0, f"{self.name}: {field.name} must be >= 0, got {value}")

    def team_reward(self, team: jax.Array, geom: Geometry, params: CoordinationParams) -> jax.Array:
        return team[None] - params.collision_penalty * geom.collisions

    def ready_targets(self, pos: jax.Array, landmark: jax.Array, dist: jax.Array, approach: jax.Array) -> jax.Array:
        """Scripted way points: wait at the stage point along `approach` until every agent
        is within reach of its landmark, then all go in together."""
        ready = jnp.all(dist < scripted.STAGE_RADIUS + 0.05, axis=0)
        return jnp.where(ready, landmark, scripted.stage_point(landmark, approach))

    def assigned(self, state: NavigationState, geom: Geometry) -> tuple[jax.Array, jax.Array, jax.Array]:
        """Greedy landmark of each agent, its position and its distance."""
        assignment = scripted.greedy_assignment(geom.landmark_dist)
        return (
            assignment,
            scripted.gather_points(state.landmark_pos, assignment),
            scripted.gather_dist(geom.landmark_dist, assignment),
        )

    def task_caption(self, state: NavigationState, params: CoordinationParams) -> str:
        return f"   phase {int(self.phase(state, params))}"


# --- Sync CN ------------------------------------------------------------------------------
@struct.dataclass
class SyncParams(CoordinationParams):
    sync_bonus: float = 1.0
    not_sync_penalty: float = 1.0


@dataclasses.dataclass(frozen=True)
class SyncCN(_Coordination):
    params: SyncParams | None = None
    name: ClassVar[str] = "sync_cn"
    params_type: ClassVar[type] = SyncParams

    def task_step(self, before, after, geom, params):
        phase = self.occupancy_phase(geom)
        team = (
            params.sync_bonus * (phase == 2)
            - params.not_sync_penalty * (phase == 1)
            - params.distance_weight * jnp.sum(geom.nearest, axis=0)
        )
        return after.task, self.team_reward(team, geom, params), jnp.zeros(after.time.shape, bool), {"phase": phase}

    def occupancy_phase(self, geom: Geometry) -> jax.Array:
        """0: no landmark occupied, 1: some, 2: all."""
        n_occupied = jnp.sum(geom.occupied, axis=0)
        return (n_occupied > 0).astype(jnp.int32) + (n_occupied == self.n_landmarks)

    def phase(self, state, params):
        return self.occupancy_phase(self.geometry(state, params))

    def scripted_actions(self, state, params=None):
        params = self.default_params if params is None else params
        geom = self.geometry(state, params)
        _, landmark, dist = self.assigned(state, geom)
        target = self.ready_targets(state.agent_pos, landmark, dist, state.agent_pos - landmark)
        return scripted.steer(state.agent_pos, state.agent_vel, target, params.physics, self.continuous)


# --- Sequential CN ------------------------------------------------------------------------
@struct.dataclass
class SequentialParams(CoordinationParams):
    completion_bonus: float = 25.0
    simultaneous_penalty: float = 1.0


@dataclasses.dataclass(frozen=True)
class SequentialCN(_Coordination):
    params: SequentialParams | None = None
    name: ClassVar[str] = "sequential_cn"
    params_type: ClassVar[type] = SequentialParams

    @property
    def task_obs_dim(self) -> int:
        return self.n_landmarks

    def reset_task(self, state):
        return jnp.zeros(state.landmark_pos.shape[:1] + state.time.shape, bool)  # visited [L, *B]

    def task_step(self, before, after, geom, params):
        visited = before.task
        n_occupied = jnp.sum(geom.occupied, axis=0)
        new_visit = geom.occupied & (n_occupied == 1)[None] & ~visited
        visited = visited | new_visit
        to_next = jnp.min(jnp.where(visited, jnp.inf, geom.nearest), axis=0)
        done = jnp.all(visited, axis=0)
        team = (
            params.completion_bonus * jnp.any(new_visit, axis=0)
            - params.simultaneous_penalty * (n_occupied >= 2)
            - params.distance_weight * jnp.where(done, 0.0, to_next)
        )
        phase = jnp.sum(visited, axis=0).astype(jnp.int32)
        return visited, self.team_reward(team, geom, params), done, {"phase": phase}

    def task_features(self, state, geom, params):
        visited = state.task.astype(state.agent_pos.dtype)
        return jnp.broadcast_to(visited[None], (self.n_agents,) + visited.shape)

    def phase(self, state, params):
        return jnp.sum(state.task, axis=0)

    def scripted_actions(self, state, params=None):
        """The first agent (in index order) whose landmark is unvisited goes in once no
        other landmark is occupied; everyone else waits at, or backs off to, a stage point."""
        params = self.default_params if params is None else params
        geom = self.geometry(state, params)
        assignment, landmark, _ = self.assigned(state, geom)
        own_visited = jnp.take_along_axis(state.task, assignment, axis=0)
        own_occupied = jnp.take_along_axis(geom.occupied, assignment, axis=0)
        first_pending = jnp.argmax(~own_visited, axis=0)
        is_next = (particles.trailing(jnp.arange(self.n_agents), own_visited.ndim) == first_pending[None]) & ~own_visited
        elsewhere = jnp.sum(geom.occupied, axis=0)[None] - own_occupied
        go = is_next & (elsewhere == 0)
        stage = scripted.stage_point(landmark, state.agent_pos - landmark)
        target = jnp.where(go[:, None], landmark, stage)
        return scripted.steer(state.agent_pos, state.agent_vel, target, params.physics, self.continuous)


# --- Swapping CN --------------------------------------------------------------------------
@struct.dataclass
class SwappingParams(CoordinationParams):
    completion_bonus: float = 25.0
    not_sync_penalty: float = 1.0


@struct.dataclass
class SwapState:
    phase: jax.Array  # [*B] int32: 0 occupy together, 1 swapped, 2 done
    target: jax.Array  # [N, *B] int32: each agent's landmark in phase 1


def _rotate_quarter(v: jax.Array) -> jax.Array:
    """(x, y) -> (-y, x) along axis 1."""
    return jnp.stack([-v[:, 1], v[:, 0]], axis=1)


@dataclasses.dataclass(frozen=True)
class SwappingCN(_Coordination):
    params: SwappingParams | None = None
    name: ClassVar[str] = "swapping_cn"
    params_type: ClassVar[type] = SwappingParams
    task_obs_dim: ClassVar[int] = 3

    def reset_task(self, state):
        return SwapState(
            phase=jnp.zeros(state.time.shape, jnp.int32),
            target=jnp.zeros((self.n_agents,) + state.time.shape, jnp.int32),
        )

    def task_step(self, before, after, geom, params):
        phase, target = before.task.phase, before.task.target
        first, second = phase == 0, phase == 1
        # Phase 0: every landmark occupied at once.
        n_occupied = jnp.sum(geom.occupied, axis=0)
        all_occupied = n_occupied == self.n_landmarks
        held = jnp.argmin(geom.landmark_dist, axis=1)
        target = jnp.where(first & all_occupied, (held + 1) % self.n_landmarks, target)
        # Phase 1: every agent on its swap target at once.
        to_target = scripted.gather_dist(geom.landmark_dist, before.task.target)
        n_arrived = jnp.sum(to_target < params.occupy_radius, axis=0)
        all_arrived = n_arrived == self.n_agents
        completed = jnp.where(first, all_occupied, second & all_arrived)
        partial = jnp.where(first, (n_occupied > 0) & ~all_occupied, second & (n_arrived > 0) & ~all_arrived)
        remaining = jnp.where(first, jnp.sum(geom.nearest, axis=0), jnp.where(second, jnp.sum(to_target, axis=0), 0.0))
        team = (
            params.completion_bonus * completed
            - params.not_sync_penalty * partial
            - params.distance_weight * remaining
        )
        phase = phase + completed
        task = SwapState(phase=phase, target=target)
        return task, self.team_reward(team, geom, params), phase == 2, {"phase": phase}

    def task_features(self, state, geom, params):
        swapping = (state.task.phase == 1).astype(state.agent_pos.dtype)
        offset = scripted.gather_points(state.landmark_pos, state.task.target) - state.agent_pos
        flag = jnp.broadcast_to(swapping[None, None], (self.n_agents, 1) + swapping.shape)
        return jnp.concatenate([flag, offset * swapping[None, None]], axis=1)

    def phase(self, state, params):
        return state.task.phase

    def scripted_actions(self, state, params=None):
        """Phase 0 as Sync CN; in phase 1 each agent waits beside its swap target, on the
        side a quarter turn from where it came, so that two swapping agents pass apart."""
        params = self.default_params if params is None else params
        geom = self.geometry(state, params)
        _, landmark, dist = self.assigned(state, geom)
        gather = scripted.gather_points
        swap_target = gather(state.landmark_pos, state.task.target)
        came_from = gather(state.landmark_pos, (state.task.target - 1) % self.n_landmarks)
        swapping = (state.task.phase == 1)[None]
        landmark = jnp.where(swapping[:, None], swap_target, landmark)
        dist = jnp.where(swapping, scripted.gather_dist(geom.landmark_dist, state.task.target), dist)
        approach = jnp.where(swapping[:, None], _rotate_quarter(came_from - swap_target), state.agent_pos - landmark)
        target = self.ready_targets(state.agent_pos, landmark, dist, approach)
        return scripted.steer(state.agent_pos, state.agent_vel, target, params.physics, self.continuous)
