"""Navigation Control (thesis section 4.3.1, table 4.1): chapter 4's coverage task.

"N agents and N fixed landmarks. The agents must move closer to all landmarks whilst
avoiding collisions ... Each agent can observe the position of all the landmarks and
other agents"; T = 25 steps; table 4.1 reports reward, # collisions and distance for
N = 3 (`preset="basic"`) and N = 10 (`preset="scalable"`). It is Cooperative
Navigation's world (MPE physics, agents and landmarks spawned uniformly in
[-1, 1]^2, landmarks independent as in simple_spread) with four changes, each read
off table 4.1 (comm-methods.md section 6.3):

- Reward of agent i, per step: -D - c_i, with D the sum over landmarks of the nearest
  agent's distance and c_i the number of other agents colliding with i: the openai
  MPE simple_spread reward (the thesis's references [103, 115]), whose weights are
  1 and 1 where mpe2 mixes the same terms as 0.5 D + 0.5 c_i (CN's `local_ratio`,
  not used here). The arithmetic: at N = 10 every method's reward over 25 steps is
  -25 (distance + 1) - # collisions / 10 to within the rounding; reward / 25 +
  distance is 1.035 to 1.077 for the eight methods with 9 to 14 collisions (CDC:
  102.68 / 25 - 3.06 = 1.047; DDPG: 115.93 / 25 - 3.6 = 1.037) and 1.158 for ST-MARL
  with 32.7. So (a) the table's distance is D averaged over the episode, the reward's
  own term; (b) the constant 1 per step is openai's known bug of counting each agent's
  collision with itself, which we do not reproduce (as CN does not): table 4.1's
  reward is our return - 25; (c) the rest, about # collisions / N, is the mean of c_i,
  so the table counts a colliding pair once per agent, twice where our `collisions`
  counts it once. mpe2's weighting would halve the distance term (CDC at N = 10: -38
  instead of -77, plus the -25). marl_transfer's simple_spread reward, clip(-mean
  matched distance, -15, 15), has no collision term and is N times smaller.
  The N = 3 distance column (0.4 +- 1.66 to 4.09 +- 6.92) fits no reduction of D: DDPG's
  4.09 would give a reward below -127 where the table has -57.3; its rewards do fit D:
  the scripted policy below scores distance 0.56 and return -14.4, that is -39.4 in the
  table's terms, and CDC scores -39.16.
- Agent size 0.05 (marl_transfer's simple_spread; CN's 0.15 is mpe2's): the table's
  collisions. Two agents collide within 0.1 instead of 0.3; random agents of size
  0.05 collide in 5.4 pairs per 25-step episode at N = 10 (10.7 counted per agent),
  the scripted policy in 5.7, where the table has 8.8 to 13.7 (ST-MARL 32.7); at size
  0.15 the scripted policy collides in 34 pairs (68 per agent) and random agents in 18,
  because at N = 10 uniformly spread landmarks are often within 0.3 of each other.
- No communication channels in the observation: own velocity, own position, the
  landmarks relative to self (2N), the other agents relative to self (2 (N - 1)):
  4N + 2 values, 14 for N = 3 and 42 for N = 10. CN keeps mpe2's 2 (N - 1)
  always-zero channels only to equal mpe2 step for step; here there is nothing to
  equal, and at N = 10 they would be 18 dead inputs beside the messages that the
  chapter 4 methods learn to send, which are the only communication.
- Episodes of 25 steps that never terminate: the thesis runs Navigation for T = 25
  and reports no time to solve, and the reward (cover the landmarks, avoid each
  other) goes on being earned after the landmarks are covered; ending on success, as
  marl_transfer does, would make the return count steps instead of distances.

Success (marl_transfer's test): every landmark matched, by the Hungarian algorithm on
the agent-landmark distances (minimum total distance, marl_transfer's
`linear_sum_assignment`), to an agent within `occupy_radius` (0.1, marl_transfer's
`--dist-threshold`). Metrics in `info`, per step, with their episode reductions:
`distance` D (mean: table 4.1's distance), `collisions` colliding pairs (sum; the
table's count is twice it), `occupied` landmarks with an agent within occupy_radius
(mean), `success` the test above (max: solved at some step, which is marl_transfer's
success, its episodes ending there), `time_to_solve` 1 while not yet solved before
this step (sum: the first step at which the test held, 25 when never; marl_transfer's
episode length). The scripted policy is CN's (greedy assignment, exact steering).
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import jax
import jax.numpy as jnp

from envs.core.environment import Metric
from envs.core.geometry import gather_dist, hungarian_assignment
from envs.navigation.cooperative_navigation import NAVIGATION_METRICS, CooperativeNavigation, Geometry, NavigationState

NAVIGATION_CONTROL_METRICS = {
    "distance": NAVIGATION_METRICS["distance"],
    "collisions": NAVIGATION_METRICS["collisions"],
    "occupied": NAVIGATION_METRICS["occupied"],
    "success": Metric("max", "every landmark matched (Hungarian) to an agent within occupy_radius", "Success rate"),
    "time_to_solve": Metric("sum", "steps until success first held (max_steps when never)", "Time"),
}


@dataclasses.dataclass(frozen=True)
class NavigationControl(CooperativeNavigation):
    """Navigation Control: CN at T = 25 with agents of size 0.05, openai's reward and no
    communication channels; success when the Hungarian-matched agents cover every landmark."""

    name: ClassVar[str] = "navigation_control"
    presets: ClassVar[dict[str, int]] = {"basic": 3, "scalable": 10}  # table 4.1
    metrics: ClassVar = NAVIGATION_CONTROL_METRICS
    table_metrics: ClassVar[tuple[str, ...]] = ("collisions", "distance")  # table 4.1
    param_defaults: ClassVar[dict] = {"max_steps": 25, "agent_size": 0.05}
    comm_channels: ClassVar[bool] = False
    landmark_color: ClassVar[tuple[int, int, int]] = (0, 0, 0)  # black, as in figure 4.6

    def reset_task(self, state: NavigationState) -> jax.Array:
        """Whether the episode has been solved so far, `[*B]`."""
        return jnp.zeros(state.time.shape, bool)

    def task_step(self, before, after, geom: Geometry, params) -> tuple:
        matched = gather_dist(geom.landmark_dist, hungarian_assignment(geom.landmark_dist))  # [N, *B]
        success = jnp.all(matched < params.occupy_radius, axis=0)
        reward = -jnp.sum(geom.nearest, axis=0)[None] - geom.collisions
        info = {"success": success, "time_to_solve": ~before.task}
        return before.task | success, reward, jnp.zeros(after.time.shape, bool), info
