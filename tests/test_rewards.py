"""Every reward and metric of the navigation tasks on hand-built states.

Agents start at rest and take the no-op action, so after the step they stand where
they were put (positions move with the old velocity), and rewards are read off the
placements alone.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs.navigation import NavigationState
from envs.navigation.coordination import SwapState

FAR = [[5.0, 5.0], [-5.0, 5.0]]  # out of everyone's way


def placed(env, agents, landmarks, task=None, velocity=None):
    agents = jnp.asarray(agents, jnp.float32)
    state = NavigationState(
        agent_pos=agents,
        agent_vel=jnp.zeros_like(agents) if velocity is None else jnp.asarray(velocity, jnp.float32),
        landmark_pos=jnp.asarray(landmarks, jnp.float32),
        time=jnp.zeros((), jnp.int32),
    )
    return state.replace(task=env.reset_task(state) if task is None else task)


def still(env, state):
    """One no-op step of the raw environment: (obs, state, reward, done, info)."""
    return env.step(jax.random.key(0), state, jnp.zeros(env.action_shape, jnp.int32))


# --- Cooperative Navigation -----------------------------------------------------------------
def test_cn_reward_mixes_global_distance_and_local_collisions():
    env = envs.make("cn", n_agents=3, auto_reset=False)
    # Agents 0 and 1 overlap (0.2 < 0.3) near landmark 0; agent 2 is 0.5 from landmark 2.
    state = placed(env, [[0.0, 0.0], [0.2, 0.0], [1.0, 1.0]], [[0.0, 0.0], [0.2, 0.5], [1.0, 0.5]])
    _, _, reward, done, info = still(env, state)
    distance = 0.0 + 0.5 + 0.5  # nearest agent of each landmark: agent 0 on it, agent 1 and agent 2 0.5 away
    np.testing.assert_allclose(reward, [-0.5 * distance - 0.5, -0.5 * distance - 0.5, -0.5 * distance], rtol=1e-5)
    np.testing.assert_allclose(info["distance"], distance, rtol=1e-5)
    assert float(info["collisions"]) == 1  # one pair
    assert int(info["occupied"]) == 1 and not bool(info["sync_occupation"]) and bool(info["not_sync_occupation"])
    assert not bool(done)


def test_cn_every_landmark_occupied_is_a_sync_occupation():
    env = envs.make("cn", n_agents=2, auto_reset=False)
    state = placed(env, [[0.0, 0.0], [1.0, 0.0]], [[0.05, 0.0], [1.0, 0.05]])
    *_, info = still(env, state)
    assert int(info["occupied"]) == 2 and bool(info["sync_occupation"]) and not bool(info["not_sync_occupation"])


def test_distance_travelled_is_the_path_length_of_all_agents():
    env = envs.make("cn", n_agents=2, auto_reset=False)
    state = placed(env, [[0.0, 0.0], [1.0, 0.0]], FAR, velocity=[[3.0, 4.0], [0.0, -1.0]])
    *_, info = still(env, state)
    np.testing.assert_allclose(info["distance_travelled"], 0.1 * 5.0 + 0.1 * 1.0, rtol=1e-5)


def test_cn_episode_ends_at_the_time_limit_only():
    env = envs.make("cn", n_agents=2, max_steps=2, auto_reset=False)
    state = placed(env, [[0.0, 0.0], [1.0, 0.0]], [[0.0, 0.0], [1.0, 0.0]])
    _, state, _, done, info = still(env, state)
    assert not bool(done)
    _, _, _, done, info = still(env, state)
    assert bool(done) and bool(info["truncated"]) and not bool(info["terminated"])


# --- Partially observable CN -----------------------------------------------------------------
def test_po_cn_hides_what_is_out_of_sight_and_counts_far_landmarks_as_one():
    env = envs.make("po_cn", auto_reset=False)  # 2 agents, vision radius 0.6
    # Agent 0 sees landmark 0 (0.3 away) but not landmark 1 (2.0) nor agent 1 (1.0).
    state = placed(env, [[0.0, 0.0], [1.0, 0.0]], [[0.3, 0.0], [0.0, 2.0]])
    obs, _, reward, _, info = still(env, state)
    np.testing.assert_allclose(obs[0, 4:6], [0.3, 0.0], atol=1e-6)  # landmark 0, relative
    np.testing.assert_allclose(obs[0, 6:8], [-1.0, -1.0])  # landmark 1: unseen
    np.testing.assert_allclose(obs[0, 8:10], [-1.0, -1.0])  # agent 1: unseen
    np.testing.assert_allclose(obs[0, 10:12], [0.0, 0.0])  # silent channel
    # Landmark 0's nearest agent is 0.3 away (seen); landmark 1's is 2.0 away: counts 1.
    np.testing.assert_allclose(reward, 0.5 * -(0.3 + 1.0), rtol=1e-5)
    np.testing.assert_allclose(info["distance"], 0.3 + 2.0, rtol=1e-5)  # the metric keeps the true distance


# --- Sync CN --------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "agents, phase, bonus",
    [
        ([[0.0, 0.0], [1.0, 0.0]], 2, 1.0),  # both landmarks occupied: +sync_bonus
        ([[0.0, 0.0], [1.0, 0.5]], 1, -1.0),  # only one: -not_sync_penalty
        ([[0.0, 0.5], [1.0, 0.5]], 0, 0.0),  # none
    ],
)
def test_sync_cn_rewards_simultaneous_occupation(agents, phase, bonus):
    env = envs.make("sync_cn", auto_reset=False)
    state = placed(env, agents, [[0.0, 0.0], [1.0, 0.0]])
    _, _, reward, _, info = still(env, state)
    distance = float(info["distance"])
    np.testing.assert_allclose(reward, bonus - distance, rtol=1e-5, atol=1e-6)
    assert int(info["phase"]) == phase
    assert bool(info["sync_occupation"]) == (phase == 2) and bool(info["not_sync_occupation"]) == (phase == 1)


def test_sync_cn_collisions_cost_each_agent():
    env = envs.make("sync_cn", auto_reset=False)
    state = placed(env, [[0.0, 0.0], [0.1, 0.0]], [[0.0, 0.0], [1.0, 0.0]])
    _, _, reward, _, info = still(env, state)
    np.testing.assert_allclose(reward, -1.0 - float(info["distance"]) - 1.0, rtol=1e-5)


# --- Sequential CN --------------------------------------------------------------------------
LANDMARKS = [[0.0, 0.0], [1.0, 0.0]]


def test_sequential_cn_first_lone_occupation_is_a_visit():
    env = envs.make("sequential_cn", auto_reset=False)
    state = placed(env, [[0.0, 0.0], [1.0, 0.6]], LANDMARKS)
    obs, state, reward, done, info = still(env, state)
    np.testing.assert_array_equal(state.task, [True, False])
    np.testing.assert_allclose(reward, 25.0 - 0.6, rtol=1e-5)  # bonus, then 0.6 to the unvisited landmark
    assert int(info["phase"]) == 1 and not bool(done)
    np.testing.assert_allclose(obs[:, -2:], [[1.0, 0.0], [1.0, 0.0]])  # every agent sees the visited mask
    # Staying on a visited landmark pays nothing more.
    _, state, reward, _, _ = still(env, state)
    np.testing.assert_allclose(reward, -0.6, rtol=1e-5)


def test_sequential_cn_simultaneous_occupation_is_penalised_and_not_a_visit():
    env = envs.make("sequential_cn", auto_reset=False)
    state = placed(env, [[0.0, 0.0], [1.0, 0.0]], LANDMARKS)
    _, state, reward, done, info = still(env, state)
    np.testing.assert_array_equal(state.task, [False, False])
    np.testing.assert_allclose(reward, -1.0, atol=1e-6)  # penalty; both landmarks at distance 0
    assert int(info["phase"]) == 0 and not bool(done)


@pytest.mark.parametrize("terminate", [False, True])
def test_sequential_cn_completes_when_every_landmark_was_visited(terminate):
    env = envs.make("sequential_cn", auto_reset=False, terminate_on_completion=terminate)
    state = placed(env, [[0.5, 0.5], [1.0, 0.0]], LANDMARKS, task=jnp.array([True, False]))
    _, state, reward, done, info = still(env, state)
    np.testing.assert_array_equal(state.task, [True, True])
    np.testing.assert_allclose(reward, 25.0, rtol=1e-5)  # no distance left to cover
    assert int(info["phase"]) == 2 and not bool(info["truncated"])
    assert bool(done) == bool(info["terminated"]) == terminate  # by default the episode runs on


# --- Swapping CN ----------------------------------------------------------------------------
def test_swapping_cn_phase_zero_ends_when_both_landmarks_are_held():
    env = envs.make("swapping_cn", auto_reset=False)
    state = placed(env, [[1.0, 0.0], [0.0, 0.05]], LANDMARKS)  # agent 0 on landmark 1, agent 1 on 0
    obs, state, reward, done, info = still(env, state)
    assert int(state.task.phase) == 1 and int(info["phase"]) == 1 and not bool(done)
    np.testing.assert_array_equal(state.task.target, [0, 1])  # each goes to the other's landmark
    np.testing.assert_allclose(reward, 25.0 - float(info["distance"]), rtol=1e-5)
    # The observation now carries the phase-1 flag and the swap target's offset.
    np.testing.assert_allclose(obs[0, -3:], [1.0, -1.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(obs[1, -3:], [1.0, 1.0, -0.05], atol=1e-6)


def test_swapping_cn_phase_zero_penalises_a_lone_occupation():
    env = envs.make("swapping_cn", auto_reset=False)
    state = placed(env, [[0.0, 0.0], [1.0, 0.5]], LANDMARKS)
    _, state, reward, _, info = still(env, state)
    np.testing.assert_allclose(reward, -1.0 - 0.5, rtol=1e-5)
    assert int(info["phase"]) == 0


@pytest.mark.parametrize("terminate", [False, True])
def test_swapping_cn_partial_phase_penalised_then_swap_completes(terminate):
    env = envs.make("swapping_cn", auto_reset=False, terminate_on_completion=terminate)
    swap = SwapState(phase=jnp.array(1), target=jnp.array([0, 1]))
    # Agent 0 has reached its target (landmark 0); agent 1 is 0.5 short of landmark 1.
    state = placed(env, [[0.0, 0.0], [1.0, 0.5]], LANDMARKS, task=swap)
    _, state, reward, done, info = still(env, state)
    np.testing.assert_allclose(reward, -1.0 - 0.5, rtol=1e-5)
    assert int(state.task.phase) == 1 and not bool(done)
    state = placed(env, [[0.0, 0.0], [1.0, 0.05]], LANDMARKS, task=swap)
    _, state, reward, done, info = still(env, state)
    np.testing.assert_allclose(reward, 25.0 - 0.05, rtol=1e-5)
    assert int(info["phase"]) == 2 and bool(done) == bool(info["terminated"]) == terminate
    _, state, reward, _, info = still(env, state)  # done: no bonus, no shaping
    np.testing.assert_allclose(reward, 0.0, atol=1e-6)
    assert int(info["phase"]) == 2


def test_swapping_cn_phase_zero_observation_hides_the_target():
    env = envs.make("swapping_cn", auto_reset=False)
    state = placed(env, [[0.3, 0.3], [0.6, 0.6]], LANDMARKS)
    obs, *_ = still(env, state)
    np.testing.assert_array_equal(obs[:, -3:], 0.0)


def test_po_cn_sees_a_near_agent_and_hides_at_the_radius():
    env = envs.make("po_cn", vision_radius=0.5, auto_reset=False)
    # Agent 1 is 0.3 from agent 0 (seen); landmark 1 is exactly 0.5 away (at the radius: unseen).
    state = placed(env, [[0.0, 0.0], [0.3, 0.0]], [[0.0, 0.2], [0.0, 0.5]])
    obs, *_ = still(env, state)
    np.testing.assert_allclose(obs[0, 8:10], [0.3, 0.0], atol=1e-6)
    np.testing.assert_allclose(obs[1, 8:10], [-0.3, 0.0], atol=1e-6)
    np.testing.assert_allclose(obs[0, 6:8], [-1.0, -1.0])
    np.testing.assert_allclose(obs[0, 4:6], [0.0, 0.2], atol=1e-6)


def test_sync_cn_sees_within_its_vision_radius():
    env = envs.make("sync_cn", auto_reset=False)
    assert env.default_params.vision_radius == 0.6
    obs, *_ = still(env, placed(env, [[0.0, 0.0], [1.0, 0.0]], [[0.0, 0.2], [1.0, 0.7]]))
    np.testing.assert_allclose(obs[0, 6:10], -1.0)  # landmark 1 and agent 1 out of sight


def test_shaping_and_collision_weights_are_params():
    env = envs.make("sync_cn", distance_weight=0.0, collision_penalty=3.0, auto_reset=False)
    state = placed(env, [[0.0, 0.0], [0.1, 0.0]], [[0.0, 0.0], [1.0, 0.0]])
    _, _, reward, _, _ = still(env, state)
    np.testing.assert_allclose(reward, -1.0 - 3.0, rtol=1e-5)  # not-sync penalty, one collision at 3


@pytest.mark.parametrize("name", ["sync_cn", "sequential_cn", "swapping_cn"])
def test_variant_landmarks_spawn_two_agent_sizes_apart(name):
    env = envs.make(name, n_agents=4)
    _, state = env.reset(jax.random.key(0), batch_shape=(4096,))
    gaps = [np.linalg.norm(state.landmark_pos[i] - state.landmark_pos[j], axis=0) for i in range(4) for j in range(i)]
    assert np.min(gaps) >= 0.3
    assert np.abs(state.landmark_pos).max() <= 1.0


def test_cn_landmarks_spawn_as_in_mpe2():
    """Uniform and independent: close landmarks happen (about 3% of pairs within 0.2)."""
    env = envs.make("cn", n_agents=2)
    _, state = env.reset(jax.random.key(0), batch_shape=(4096,))
    gap = np.linalg.norm(state.landmark_pos[0] - state.landmark_pos[1], axis=0)
    assert 0.01 < np.mean(gap < 0.2) < 0.06
