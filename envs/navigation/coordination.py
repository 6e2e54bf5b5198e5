"""Synchronous, Sequential and Swapping Cooperative Navigation (thesis section 3.3.1).

No public code exists for these three tasks; the thesis gives one paragraph each.
These are the project's definitions. All three keep Cooperative Navigation's world
(N agents, N landmarks, MPE physics, fixed 100-step episodes, two agents by default
as in the thesis) and its metrics, and add a phase index to `info["phase"]` (the
phase bar of figures 3.3 and 3.4). A landmark is *occupied* when its nearest agent is
within `occupy_radius` (0.1, mpe2's capture radius). Landmarks spawn at least two
agent sizes (0.3) apart, so that one agent can never hold two landmarks and two
agents can hold two landmarks without colliding. Rewards are shared by the team,
minus `collision_penalty` per other agent an agent collides with, as in CN's local
term, plus shaping: `-distance_weight` times a distance still to cover.

Sync CN: "occupy the landmarks exactly at the same time ... penalised when the
landmarks are not occupied at the same time". Per step: `+sync_bonus` when every
landmark is occupied, `-not_sync_penalty` when some but not all are, and
`-distance_weight * distance` (CN's global term). Phase: 0 no landmark occupied, 1
some, 2 all (the thesis's three shades of grey). The thesis calls partial
observability "the main challenge in Sync CN" (section 3.6.1) and credits
MA-MADDPG's observation sharing for its score (section 3.4.1), so the agents see
only within `vision_radius` 0.6, as in PO CN.

Sequential CN: "occupy landmarks sequentially and avoid to reach them
simultaneously ... occupying the landmarks at the same time is penalised". A
landmark is *visited* when it becomes occupied while no other landmark is; each
visit pays `completion_bonus` once; every step with two or more landmarks occupied
costs `simultaneous_penalty`; shaping is the distance from the nearest agent to the
nearest unvisited landmark. Phase: the number of landmarks visited; the last phase
(all visited) runs to the end of the episode, as in figure 3.3a ("the task has
already been solved and there are no more changes"). Each agent observes the visited
mask (N extra columns): the reward depends on it, and observing it keeps the task
Markov for feed-forward learners.

Swapping CN: "reach the landmarks and occupy them at same time. Then, they need to
swap their landmarks and repeat the same process". Phase 0 ends when every landmark
is occupied at once; each agent's target is then the landmark after the one it
holds (its nearest), in index order: for two agents, the other's. Phase 1 ends when
every agent is within `occupy_radius` of its target at once; phase 2 (done) runs to
the end of the episode. Each phase end pays `completion_bonus`; a step in which some
but not all of the current phase's targets are held costs `not_sync_penalty`;
shaping is CN's global term in phase 0 and the sum of distances to the swap targets
in phase 1. Each agent observes a phase-1 flag and its target's relative position (3
columns; the position, like every other, only within `vision_radius`), without which
the target would have to be remembered.

With `terminate_on_completion=True` Sequential and Swapping CN end the episode when
the task is done (the learners then see terminal states); the default keeps the
thesis's fixed-length episodes, so that returns and distances travelled compare.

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
from envs.core.environment import Circle, Metric, check
from envs.core.geometry import gather_dist, gather_points
from envs.navigation import scripted
from envs.navigation.cooperative_navigation import (
    NAVIGATION_METRICS,
    CooperativeNavigation,
    Geometry,
    NavigationParams,
    NavigationState,
)

PHASE_METRIC = {"phase": Metric("max", "phase index reached", "Phase reached")}


@struct.dataclass
class CoordinationParams(NavigationParams):
    distance_weight: float = 1.0
    collision_penalty: float = 1.0


@struct.dataclass
class CompletionParams(CoordinationParams):
    """The tasks with an end: Sequential and Swapping CN."""

    completion_bonus: float = 25.0
    terminate_on_completion: bool = False


@dataclasses.dataclass(frozen=True)
class _Coordination(CooperativeNavigation):
    """Shared configuration of the three coordination variants."""

    n_agents: int = 2
    min_agents: ClassVar[int] = 2
    metrics: ClassVar = {**NAVIGATION_METRICS, **PHASE_METRIC}
    # Table 3.1's "average distance" of Sequential and Swapping CN is a path length.
    table_metrics: ClassVar[tuple[str, ...]] = ("distance_travelled",)
    spread_landmarks: ClassVar[bool] = True

    def validate(self, params: CoordinationParams) -> None:
        super().validate(params)
        for field in dataclasses.fields(params):
            if field.name.endswith(("_bonus", "_penalty", "_weight")):
                value = getattr(params, field.name)
                check(value >= 0, f"{self.name}: {field.name} must be >= 0, got {value}")

    def team_reward(self, team: jax.Array, geom: Geometry, params: CoordinationParams) -> jax.Array:
        return team[None] - params.collision_penalty * geom.collisions

    def phase(self, state: NavigationState, params: CoordinationParams) -> jax.Array:
        raise NotImplementedError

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
    table_metrics: ClassVar[tuple[str, ...]] = ("sync_occupation", "not_sync_occupation")
    param_defaults: ClassVar[dict] = {"vision_radius": 0.6}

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
        return (geom.n_occupied > 0).astype(jnp.int32) + (geom.n_occupied == self.n_landmarks)

    def phase(self, state, params):
        return self.occupancy_phase(self.geometry(state, params))

    def scripted_actions(self, state, params=None):
        params = self.resolve(params)
        _, landmark, dist = scripted.assigned_landmarks(state.landmark_pos, self.geometry(state, params).landmark_dist)
        target = scripted.together(landmark, dist, state.agent_pos - landmark)
        return scripted.steer(state.agent_pos, state.agent_vel, target, params.physics, self.continuous)


# --- Sequential CN ------------------------------------------------------------------------
@struct.dataclass
class SequentialParams(CompletionParams):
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
        new_visit = geom.occupied & (geom.n_occupied == 1)[None] & ~visited
        visited = visited | new_visit
        to_next = jnp.min(jnp.where(visited, jnp.inf, geom.nearest), axis=0)
        done = jnp.all(visited, axis=0)
        team = (
            params.completion_bonus * jnp.any(new_visit, axis=0)
            - params.simultaneous_penalty * (geom.n_occupied >= 2)
            - params.distance_weight * jnp.where(done, 0.0, to_next)
        )
        phase = jnp.sum(visited, axis=0).astype(jnp.int32)
        return visited, self.team_reward(team, geom, params), done & params.terminate_on_completion, {"phase": phase}

    def task_features(self, state, geom, params):
        visited = state.task.astype(state.agent_pos.dtype)
        return jnp.broadcast_to(visited[None], (self.n_agents,) + visited.shape)

    def phase(self, state, params):
        return jnp.sum(state.task, axis=0)

    def scripted_actions(self, state, params=None):
        """The first agent (in index order) whose landmark is unvisited goes in once no
        other landmark is occupied; everyone else waits at, or backs off to, a stage point."""
        params = self.resolve(params)
        geom = self.geometry(state, params)
        assignment, landmark, _ = scripted.assigned_landmarks(state.landmark_pos, geom.landmark_dist)
        own_visited = jnp.take_along_axis(state.task, assignment, axis=0)
        own_occupied = jnp.take_along_axis(geom.occupied, assignment, axis=0)
        first_pending = jnp.argmax(~own_visited, axis=0)
        is_next = (particles.trailing(jnp.arange(self.n_agents), own_visited.ndim) == first_pending[None]) & ~own_visited
        go = is_next & (geom.n_occupied[None] - own_occupied == 0)
        target = jnp.where(go[:, None], landmark, scripted.stage_point(landmark, state.agent_pos - landmark))
        return scripted.steer(state.agent_pos, state.agent_vel, target, params.physics, self.continuous)


# --- Swapping CN --------------------------------------------------------------------------
@struct.dataclass
class SwappingParams(CompletionParams):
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
        occupying, swapping = phase == 0, phase == 1
        # Phase 0: every landmark occupied at once (by different agents: landmarks are >= 0.3 apart).
        all_occupied = geom.n_occupied == self.n_landmarks
        held = jnp.argmin(geom.landmark_dist, axis=1)
        target = jnp.where(occupying & all_occupied, (held + 1) % self.n_landmarks, target)
        # Phase 1: every agent on its swap target at once.
        to_target = gather_dist(geom.landmark_dist, before.task.target)
        n_arrived = jnp.sum(to_target < params.occupy_radius, axis=0)
        all_arrived = n_arrived == self.n_agents
        completed = jnp.where(occupying, all_occupied, swapping & all_arrived)
        partial = jnp.where(occupying, (geom.n_occupied > 0) & ~all_occupied, swapping & (n_arrived > 0) & ~all_arrived)
        remaining = jnp.where(occupying, jnp.sum(geom.nearest, axis=0), jnp.where(swapping, jnp.sum(to_target, axis=0), 0.0))
        team = params.completion_bonus * completed - params.not_sync_penalty * partial - params.distance_weight * remaining
        phase = phase + completed
        terminated = (phase == 2) & params.terminate_on_completion
        return SwapState(phase=phase, target=target), self.team_reward(team, geom, params), terminated, {"phase": phase}

    def task_features(self, state, geom, params):
        swapping = (state.task.phase == 1)[None, None]
        offset = gather_points(state.landmark_pos, state.task.target) - state.agent_pos
        seen = gather_dist(geom.landmark_dist, state.task.target) < params.vision_radius
        offset = jnp.where(seen[:, None], offset, params.unseen_value)
        flag = jnp.broadcast_to(swapping.astype(offset.dtype), (self.n_agents, 1) + state.time.shape)
        return jnp.concatenate([flag, jnp.where(swapping, offset, 0.0)], axis=1)

    def phase(self, state, params):
        return state.task.phase

    def task_circles(self, state, params, colors):
        """In phase 1, each agent's swap target ringed in the agent's colour."""
        if int(state.task.phase) != 1:
            return []
        targets = state.landmark_pos[state.task.target]
        return [Circle(*target, 2 * float(params.occupy_radius), color, dashed=True) for target, color in zip(targets, colors)]

    def scripted_actions(self, state, params=None):
        """Phase 0 as Sync CN; in phase 1 each agent waits beside its swap target, on the
        side a quarter turn from where it came, so that two swapping agents pass apart."""
        params = self.resolve(params)
        geom = self.geometry(state, params)
        _, landmark, dist = scripted.assigned_landmarks(state.landmark_pos, geom.landmark_dist)
        swap_target = gather_points(state.landmark_pos, state.task.target)
        came_from = gather_points(state.landmark_pos, (state.task.target - 1) % self.n_landmarks)
        swapping = (state.task.phase == 1)[None]
        landmark = jnp.where(swapping[:, None], swap_target, landmark)
        dist = jnp.where(swapping, gather_dist(geom.landmark_dist, state.task.target), dist)
        approach = jnp.where(swapping[:, None], _rotate_quarter(came_from - swap_target), state.agent_pos - landmark)
        target = scripted.together(landmark, dist, approach)
        return scripted.steer(state.agent_pos, state.agent_vel, target, params.physics, self.continuous)
