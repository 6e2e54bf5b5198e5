"""The chapter 4 swarm tasks (thesis section 4.3.1, table 4.1): Formation, Line and
Dynamic Pack Control, any number of agents.

Common world (comm-methods.md section 6.2, marl_transfer and mpe2 1.2): N agents spawn
uniformly in [-1, 1]^2 at rest and collide with each other (the MPE physics of
`envs.core.particles`); landmarks do not collide. Actions are MPE's five discrete ones
(or 2-D forces with `continuous=True`). Every agent gets the same (team) reward.
Episodes last 50 steps (thesis: T = 50), and Formation and Line end early on success.
Observation sizes do not depend on N, so one policy runs with any team size.

Formation and Line (`GoalControl`) are `mpe2.simple_formation_v2` and `simple_line_v2`
(with `max_cycles=50` and `terminate_on_success=True`) step for step
(tests/test_swarm.py): N goal points, matched to the agents by the Hungarian algorithm
on the agent x goal distance matrix after every move (`geometry.hungarian_assignment`,
inside the jitted step); reward -mean_i clip(d_i, 0, 2) over the matched distances d_i;
success when every d_i < 0.05.

Dynamic Pack Control (`PackControl`) has no public definition; ours is in its docstring.

Metrics in `info`, one scalar per environment and step (`metrics` says how each becomes
an episode value in `envs.evaluate`):
- `collisions`: colliding pairs of agents (centres closer than two agent sizes), summed.
- `distance`: Formation and Line, the mean matched distance (unclipped); Pack, the
  farthest agent's distance to the landmark (table 4.3). Mean over the episode.
- `time_to_solve` (Formation, Line): 1 on every step, summed: the episode ends on
  success, so the sum is the step at which it was solved, or `max_steps` (50) when it
  was not (table 4.1 reports 50 for unsolved episodes).
- `success` (Formation, Line): whether the step solved the task; the episode's maximum
  says whether it was solved.
- `caught` (Pack): whether the pack caught the landmark on this step, summed: targets
  caught.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs.core import geometry, particles
from envs.core.environment import Circle, Environment, Metric, Scene, check, check_fields
from envs.navigation.cooperative_navigation import AGENT_COLORS
from envs.swarm import scripted

LEADER_COLOR = (220, 40, 40)  # red, as the leaders of figures 4.6 and 4.7
LANDMARK_COLOR = (0, 0, 0)  # black, as the landmarks of figures 4.6 and 4.7
GOAL_COLOR = (150, 150, 150)  # goal points, dashed

COLLISIONS = Metric("sum", "colliding pairs of agents", "# collisions")
GOAL_METRICS = {
    "collisions": COLLISIONS,
    "distance": Metric("mean", "mean distance of the agents to their matched goal points", "Distance"),
    "time_to_solve": Metric("sum", "1 per step: the step of success, max_steps when unsolved", "Time"),
    "success": Metric("max", "every matched distance below success_distance", "Success Rate"),
}
PACK_METRICS = {
    "collisions": COLLISIONS,
    "distance": Metric("mean", "the farthest agent's distance to the landmark", "Distance"),
    "caught": Metric("sum", "landmark caught: every agent within catch_radius", "Targets caught"),
}


@struct.dataclass
class SwarmParams:
    physics: particles.PhysicsParams = particles.PhysicsParams()
    max_steps: int = 50  # thesis section 4.3.1: T = 50
    agent_size: float = 0.05
    landmark_size: float = 0.03


@struct.dataclass
class FormationParams(SwarmParams):
    success_distance: float = 0.05  # marl_transfer and mpe2 hard-code 0.05
    distance_clip: float = 2.0  # reward -mean clip(d, 0, distance_clip)
    radius: float = 0.5  # of the circle of goal points


@struct.dataclass
class LineParams(SwarmParams):
    success_distance: float = 0.05
    distance_clip: float = 2.0
    length: float = 1.25  # distance between the two landmarks
    agent_size: float = 0.03  # mpe2's simple_line sizes
    landmark_size: float = 0.02


@struct.dataclass
class PackParams(SwarmParams):
    catch_radius: float = 0.2
    catch_bonus: float = 450.0
    landmark_size: float = 0.05


@struct.dataclass
class SwarmState:
    agent_pos: jax.Array  # [N, 2, *B]
    agent_vel: jax.Array  # [N, 2, *B]
    landmark_pos: jax.Array  # [L, 2, *B]
    time: jax.Array  # [*B] int32


@dataclasses.dataclass(frozen=True)
class SwarmControl(Environment):
    """The shared world: spawn, physics, collisions, observation, scene. A task says how
    its landmarks spawn (`spawn_landmarks`) and what a move earns (`task_step`)."""

    n_agents: int = 4
    continuous: bool = False
    params: SwarmParams | None = None

    state_type: ClassVar[type] = SwarmState
    action_names: ClassVar[tuple[str, ...]] = particles.ACTION_NAMES
    min_agents: ClassVar[int] = 2
    #: As for the navigation tasks: the pair interactions are unrolled slices.
    max_agents: ClassVar[int] = 32
    max_agents_reason: ClassVar[str] = "the N (N - 1) / 2 pair interactions are unrolled: compile time grows as N^2"
    n_landmarks: ClassVar[int]

    @property
    def obs_dim(self) -> int:
        return 4 + 2 * self.n_landmarks

    def validate(self, params: SwarmParams) -> None:
        p, name = params, self.name
        check_fields(name, p)
        check(p.max_steps >= 1, f"{name}: max_steps (episode length) must be >= 1, got {p.max_steps}")
        check(p.agent_size > 0, f"{name}: agent_size must be > 0, got {p.agent_size}")
        check(p.landmark_size > 0, f"{name}: landmark_size must be > 0, got {p.landmark_size}")
        particles.check_physics(name, p.physics)
        self.validate_task(p)

    def validate_task(self, params: SwarmParams) -> None:
        """The task's own parameter checks."""

    # --- dynamics -----------------------------------------------------------------------
    def reset_env(self, key: jax.Array, params: SwarmParams, batch_shape: tuple[int, ...]) -> tuple:
        key_agents, key_landmarks = jax.random.split(key)
        agent_pos = jax.random.uniform(key_agents, (self.n_agents, 2) + batch_shape, minval=-1.0, maxval=1.0)
        state = SwarmState(
            agent_pos=agent_pos,
            agent_vel=jnp.zeros_like(agent_pos),
            landmark_pos=self.spawn_landmarks(key_landmarks, params, batch_shape),
            time=jnp.zeros(batch_shape, jnp.int32),
        )
        return self.observe(state), state

    def step_env(self, key: jax.Array, state: SwarmState, actions: jax.Array, params: SwarmParams) -> tuple:
        pos, vel = particles.world_step(
            state.agent_pos, state.agent_vel, actions, params.agent_size, params.physics, self.continuous
        )
        moved = state.replace(agent_pos=pos, agent_vel=vel, time=state.time + 1)
        _, pair_dist = particles.pair_deltas(pos)
        collisions = jnp.sum((pair_dist < 2.0 * params.agent_size).astype(pos.dtype), axis=0)
        moved, reward, terminated, info = self.task_step(key, moved, params)
        reward = jnp.broadcast_to(reward[None], (self.n_agents,) + reward.shape)  # one team reward
        return self.observe(moved), moved, reward, terminated, {"collisions": collisions, **info}

    def observe(self, state: SwarmState) -> jax.Array:
        """`[N, obs_dim, *B]`: own velocity, own position, each landmark relative to self
        (mpe2's order)."""
        relative = state.landmark_pos[None] - state.agent_pos[:, None]  # [N, L, 2, *B]
        shape = (self.n_agents, 2 * self.n_landmarks) + state.time.shape
        return jnp.concatenate([state.agent_vel, state.agent_pos, relative.reshape(shape)], axis=1)

    def spawn_landmarks(self, key: jax.Array, params: SwarmParams, batch_shape: tuple[int, ...]) -> jax.Array:
        """Landmark positions `[L, 2, *batch_shape]` at the start of an episode."""
        raise NotImplementedError

    def task_step(self, key: jax.Array, moved: SwarmState, params: SwarmParams) -> tuple:
        """(state, team reward [*B], terminated [*B], task info) after the agents moved."""
        raise NotImplementedError

    # --- rendering ----------------------------------------------------------------------
    def agent_colors(self) -> list[tuple[int, int, int]]:
        return [AGENT_COLORS[i % len(AGENT_COLORS)] for i in range(self.n_agents)]

    def scene(self, state: SwarmState, params: SwarmParams | None = None) -> Scene:
        params = self.resolve(params)
        size = float(params.agent_size)
        agents = [Circle(*p, size, color) for p, color in zip(np.asarray(state.agent_pos), self.agent_colors())]
        landmarks = [Circle(*p, float(params.landmark_size), LANDMARK_COLOR) for p in np.asarray(state.landmark_pos)]
        return Scene(tuple(agents + self.scene_marks(state, params) + landmarks), f"t = {int(state.time)}")

    def scene_marks(self, state: SwarmState, params: SwarmParams) -> list[Circle]:
        """Dashed marks drawn over the agents (goal points)."""
        return []


@dataclasses.dataclass(frozen=True)
class GoalControl(SwarmControl):
    """Formation and Line: N goal points, Hungarian-matched to the agents after every move."""

    metrics: ClassVar = GOAL_METRICS
    table_metrics: ClassVar[tuple[str, ...]] = ("time_to_solve", "success")  # table 4.1
    presets: ClassVar = {"basic": 4, "scalable": 10}  # table 4.1

    def validate_task(self, params: FormationParams | LineParams) -> None:
        name = self.name
        check(params.success_distance > 0, f"{name}: success_distance must be > 0, got {params.success_distance}")
        check(params.distance_clip > 0, f"{name}: distance_clip must be > 0, got {params.distance_clip}")

    def goal_points(self, state: SwarmState, params: SwarmParams) -> jax.Array:
        """The N goal points `[N, 2, *B]` of a state."""
        raise NotImplementedError

    def matching(self, state: SwarmState, params: SwarmParams) -> tuple[jax.Array, jax.Array, jax.Array]:
        """(goal points `[N, 2, *B]`, each agent's matched goal `[N, *B]`, its distance `[N, *B]`):
        the Hungarian matching of marl_transfer and mpe2 (`linear_sum_assignment` on the
        agent x goal distance matrix)."""
        goals = self.goal_points(state, params)
        dist = particles.distances(state.agent_pos, goals)
        match = geometry.hungarian_assignment(dist)
        return goals, match, geometry.gather_dist(dist, match)

    def task_step(self, key: jax.Array, moved: SwarmState, params: FormationParams | LineParams) -> tuple:
        _, _, matched = self.matching(moved, params)
        reward = -jnp.mean(jnp.clip(matched, 0.0, params.distance_clip), axis=0)
        success = jnp.all(matched < params.success_distance, axis=0)
        info = {"distance": jnp.mean(matched, axis=0), "time_to_solve": jnp.ones_like(reward), "success": success}
        return moved, reward, success, info

    def scripted_actions(self, state: SwarmState, params: SwarmParams | None = None) -> jax.Array:
        """Reference policy: every agent heads for its matched goal point."""
        params = self.resolve(params)
        goals, match, _ = self.matching(state, params)
        return scripted.to_goals(state, geometry.gather_points(goals, match), params.physics, self.continuous)

    def scene_marks(self, state: SwarmState, params: SwarmParams) -> list[Circle]:
        goals = np.asarray(self.goal_points(state, params))
        return [Circle(*p, float(params.agent_size), GOAL_COLOR, dashed=True) for p in goals]


@dataclasses.dataclass(frozen=True)
class FormationControl(GoalControl):
    """Formation Control: the agents form a regular N-gon of radius 0.5 around one landmark.

    As `mpe2.simple_formation_v2` (and marl_transfer's simple_formation): agent size 0.05,
    landmark size 0.03, the landmark uniform in [-0.5, 0.5]^2. Observation (6): own
    velocity, own position, landmark relative to self. Goal point k lies at angle
    theta_min + 2 pi k / N on the circle of radius 0.5 around the landmark, where
    theta_min is the smallest polar angle (in [0, 2 pi)) of any agent around the
    landmark, recomputed after every move: the polygon turns with the agents.
    """

    name: ClassVar[str] = "formation_control"
    params_type: ClassVar[type] = FormationParams
    n_landmarks: ClassVar[int] = 1

    def validate_task(self, params: FormationParams) -> None:
        super().validate_task(params)
        check(params.radius > 0, f"{self.name}: radius must be > 0, got {params.radius}")

    def spawn_landmarks(self, key: jax.Array, params: FormationParams, batch_shape: tuple[int, ...]) -> jax.Array:
        return jax.random.uniform(key, (1, 2) + batch_shape, minval=-0.5, maxval=0.5)

    def goal_points(self, state: SwarmState, params: FormationParams) -> jax.Array:
        centre = state.landmark_pos[0]  # [2, *B]
        relative = state.agent_pos - centre[None]
        angle = jnp.arctan2(relative[:, 1], relative[:, 0])  # [N, *B]
        theta_min = jnp.min(jnp.where(angle < 0, angle + 2 * np.pi, angle), axis=0)
        k = particles.trailing(jnp.arange(self.n_agents, dtype=angle.dtype), angle.ndim)
        theta = theta_min[None] + k * (2 * np.pi / self.n_agents)
        return centre[None] + params.radius * jnp.stack([jnp.cos(theta), jnp.sin(theta)], axis=1)


#: Line Control's second landmark: the direction turns by this step until the landmark
#: is inside the arena (mpe2's loop), at most this many times (a full turn).
LINE_TURN, LINE_TURNS = np.radians(5.0), 72


def line_end(start: jax.Array, theta: jax.Array, length: jax.Array) -> jax.Array:
    """mpe2's second landmark `[2, *B]`: start + length (cos, sin)(theta + k 5 degrees) for
    the smallest k >= 0 that puts it strictly inside (-1, 1)^2.

    mpe2 turns in a `while` loop; here all 72 turns of a full circle are candidates and
    the first inside one is taken (a fixed shape, no data-dependent loop under jit or
    vmap). From any start in [-0.25, 0.25]^2 with length <= 1.5 the inside directions
    span at least 22 degrees, so some candidate always is."""
    turns = particles.trailing(jnp.arange(LINE_TURNS, dtype=theta.dtype), theta.ndim + 1)
    angle = theta[None] + LINE_TURN * turns  # [K, *B]
    ends = start[None] + length * jnp.stack([jnp.cos(angle), jnp.sin(angle)], axis=1)  # [K, 2, *B]
    inside = jnp.all(jnp.abs(ends) < 1.0, axis=1)  # [K, *B]
    return jnp.take_along_axis(ends, jnp.argmax(inside, axis=0)[None, None], axis=0)[0]


@dataclasses.dataclass(frozen=True)
class LineControl(GoalControl):
    """Line Control: the agents spread evenly on the segment between two landmarks.

    As `mpe2.simple_line_v2` (and marl_transfer's simple_line): agent size 0.03,
    landmark size 0.02. Landmark 0 is uniform in [-0.25, 0.25]^2, landmark 1 lies 1.25
    away at angle theta ~ U(0, 2 pi), turned by 5 degrees until it is inside the arena
    (`line_end`). Observation (8): own velocity, own position, both landmarks relative
    to self. Goal point k = L0 + k / (N - 1) (L1 - L0), k = 0..N-1, both ends included:
    fixed for the episode.
    """

    name: ClassVar[str] = "line_control"
    params_type: ClassVar[type] = LineParams
    n_landmarks: ClassVar[int] = 2

    def validate_task(self, params: LineParams) -> None:
        super().validate_task(params)
        check(
            (params.length > 0) & (params.length <= 1.5),
            f"{self.name}: length must be in (0, 1.5] (a longer line may find no direction that keeps the second"
            f" landmark inside the arena), got {params.length}",
        )

    def spawn_landmarks(self, key: jax.Array, params: LineParams, batch_shape: tuple[int, ...]) -> jax.Array:
        key_start, key_theta = jax.random.split(key)
        start = jax.random.uniform(key_start, (2,) + batch_shape, minval=-0.25, maxval=0.25)
        theta = jax.random.uniform(key_theta, batch_shape, maxval=2 * np.pi)
        return jnp.stack([start, line_end(start, theta, params.length)])

    def goal_points(self, state: SwarmState, params: LineParams) -> jax.Array:
        start, end = state.landmark_pos[0], state.landmark_pos[1]
        fraction = particles.trailing(jnp.arange(self.n_agents, dtype=start.dtype) / (self.n_agents - 1), start.ndim + 1)
        return start[None] + fraction * (end - start)[None]


@dataclasses.dataclass(frozen=True)
class PackControl(SwarmControl):
    """Dynamic Pack Control: the pack, guided by two leaders, catches a moving landmark.

    The thesis (section 4.3.1) gives: N agents, the first two leaders that observe the
    landmark, N - 2 members that "can only see their current location"; "once a
    landmark is occupied, it moves to a different location"; "when a landmark is reached
    by all the agents, the environment returns a higher reward"; T = 50; metrics reward,
    distance (the farthest agent's, table 4.3) and targets caught. No public code exists
    (comm-methods.md section 6.4). Our definition:

    - World: agents of size 0.05 as in Formation; one landmark (size 0.05) uniform in the
      arena [-1, 1]^2, at reset and after each catch.
    - Observation (7), one layout for every agent so that one shared policy serves the
      whole pack at any N: own velocity, own position, the landmark relative to self
      times the leader flag (zeros for members), the leader flag (1 for the two leaders).
    - Caught: every agent within `catch_radius` 0.2 of the landmark. Colliding agents of
      size 0.05 fit within it: the centres of N packed discs of radius 0.05 fit in a
      circle of radius 0.115 for N = 8, 0.14 for N = 10, 0.18 for N = 16 (and pushing
      agents overlap, 100 x penetration = force). On a catch the landmark respawns
      uniformly in the arena; the step's reward and metrics use the landmark that was
      caught, the observation shows the new one. No termination: several catches per
      episode are possible.
    - Team reward per step: -(max_i d_i + mean_i d_i) + catch_bonus (450) on a catch,
      d_i the distance of agent i to the landmark.

    The arithmetic, from table 4.1 (comm-methods.md section 6.4). With D the table's
    distance (the episode mean of the farthest distance, our `distance`) and R the
    return over 50 steps, a method without catches has per-step reward / D = -R / (50 D):
    DDPG 1.28, MADDPG 1.59, MAAC 1.52, ST-MARL 1.70, When2Com 1.64 at N = 4; DDPG 1.22,
    MADDPG 1.82, MAAC 1.83, ST-MARL 1.75 at N = 8. Shaping by -max gives exactly 1, by
    -mean at most 1; -(max + mean) gives 1 + mean / max, which lies in [1 + 1/N, 2]
    ([1.25, 2] for N = 4, [1.125, 2] for N = 8): every row fits, and the lowest ratios
    are DDPG's, whose agents scatter (one far straggler, mean / max small). The shaping
    is also invariant to N, as the table's is (it does not double from N = 4 to 8). The
    bonus B then solves R = -ratio 50 D + B caught for the rows with catches, the ratio
    in [1 + 1/N, 2]: CDC 456-498 (N = 4) and 346-486 (N = 8), CommNet 447-499, IS
    377-427 and 330-471, TarMAC 418-568; 450 lies in nearly every range. (MADDPG's N = 4
    row, 0.2 catches, would need ratio 2.8 with any such bonus; 0.02 would fit: a likely
    misprint.)
    """

    name: ClassVar[str] = "pack_control"
    metrics: ClassVar = PACK_METRICS
    table_metrics: ClassVar[tuple[str, ...]] = ("distance", "caught")  # table 4.1
    presets: ClassVar = {"basic": 4, "scalable": 8}  # table 4.1
    params_type: ClassVar[type] = PackParams
    min_agents: ClassVar[int] = 3  # two leaders and at least one member
    n_landmarks: ClassVar[int] = 1
    n_leaders: ClassVar[int] = 2

    @property
    def obs_dim(self) -> int:
        return 4 + 2 + 1  # velocity, position, landmark (leaders only), leader flag

    def validate_task(self, params: PackParams) -> None:
        check(params.catch_radius > 0, f"{self.name}: catch_radius must be > 0, got {params.catch_radius}")
        check(params.catch_bonus >= 0, f"{self.name}: catch_bonus must be >= 0, got {params.catch_bonus}")

    def leader_flag(self, batch_shape: tuple[int, ...]) -> jax.Array:
        """`[N, *B]` float: 1 for the leaders (the first two agents), 0 for the members."""
        flag = (np.arange(self.n_agents) < self.n_leaders).astype(np.float32)
        return jnp.broadcast_to(particles.trailing(jnp.asarray(flag), 1 + len(batch_shape)), (self.n_agents,) + batch_shape)

    def observe(self, state: SwarmState) -> jax.Array:
        leader = self.leader_flag(state.time.shape)[:, None]  # [N, 1, *B]
        landmark = (state.landmark_pos[0][None] - state.agent_pos) * leader
        return jnp.concatenate([state.agent_vel, state.agent_pos, landmark, leader], axis=1)

    def spawn_landmarks(self, key: jax.Array, params: PackParams, batch_shape: tuple[int, ...]) -> jax.Array:
        return jax.random.uniform(key, (1, 2) + batch_shape, minval=-1.0, maxval=1.0)

    def task_step(self, key: jax.Array, moved: SwarmState, params: PackParams) -> tuple:
        dist = particles.distances(moved.agent_pos, moved.landmark_pos)[:, 0]  # [N, *B]
        farthest = jnp.max(dist, axis=0)
        caught = farthest < params.catch_radius
        reward = -(farthest + jnp.mean(dist, axis=0)) + params.catch_bonus * caught

        def respawn(_):  # drawn only on steps with a catch: each random call is a loop on the CPU
            fresh = self.spawn_landmarks(key, params, caught.shape)
            return jnp.where(caught, fresh, moved.landmark_pos)

        landmark = jax.lax.cond(jnp.any(caught), respawn, lambda _: moved.landmark_pos, None)
        info = {"distance": farthest, "caught": caught}
        return moved.replace(landmark_pos=landmark), reward, jnp.zeros(caught.shape, bool), info

    def scripted_actions(self, state: SwarmState, params: PackParams | None = None) -> jax.Array:
        """Reference policy: the leaders head for the landmark, each member for its nearest
        leader (from the state: members cannot see the leaders in their observation; a
        learned pack must pass that on by communicating)."""
        params = self.resolve(params)
        targets = scripted.follow_leaders(state.agent_pos, state.landmark_pos[0], self.n_leaders)
        return scripted.to_goals(state, targets, params.physics, self.continuous)

    def agent_colors(self) -> list[tuple[int, int, int]]:
        return [LEADER_COLOR] * self.n_leaders + super().agent_colors()[self.n_leaders :]
