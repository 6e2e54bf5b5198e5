"""Navigation Control (chapter 4): reward, collisions and success on hand-built states, the
observation layout, the presets and the episode metrics."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs.evaluation import episode_metrics, play
from envs.navigation import NavigationState

ENV = envs.make("navigation_control", auto_reset=False)
PARAMS = ENV.default_params
LANDMARKS = [[0.0, 0.0], [0.5, 0.0], [0.0, 0.5]]


def state_at(agents, landmarks=LANDMARKS, solved=False):
    agents = jnp.asarray(agents, jnp.float32)
    return NavigationState(
        agent_pos=agents,
        agent_vel=jnp.full_like(agents, 0.1),
        landmark_pos=jnp.asarray(landmarks, jnp.float32),
        time=jnp.asarray(3, jnp.int32),
        task=jnp.asarray(solved),
    )


@jax.jit
def rules(state):
    geom = ENV.geometry(state, PARAMS)
    solved, reward, terminated, info = ENV.task_step(state, state, geom, PARAMS)
    return solved, reward, terminated, {**ENV.navigation_info(state, state, geom), **info}


def task_step(state):
    """(solved, reward, info) of the task rules on `state` as reached by a move."""
    solved, reward, terminated, info = rules(state)
    assert not bool(terminated)  # the episode runs its 25 steps
    return solved, reward, info


def test_defaults_and_presets():
    assert ENV.n_agents == 3 and PARAMS.max_steps == 25 and PARAMS.agent_size == 0.05
    assert envs.make("navigation_control", preset="basic").n_agents == 3
    scalable = envs.make("navigation_control", preset="scalable")
    assert scalable.n_agents == 10 and scalable.obs_dim == 42


def test_covered_landmarks_succeed_and_cost_their_distances():
    solved, reward, info = task_step(state_at([[0.05, 0.0], [0.5, 0.08], [0.0, 0.59]]))
    np.testing.assert_allclose(reward, -(0.05 + 0.08 + 0.09), rtol=1e-5)  # no collisions: -D for everyone
    np.testing.assert_allclose(info["distance"], 0.22, rtol=1e-5)
    assert bool(info["success"]) and bool(solved) and float(info["collisions"]) == 0
    assert bool(info["time_to_solve"])  # not solved before this step: it counts


def test_success_needs_one_agent_per_landmark():
    """Every landmark is occupied (agent 0 sits between two), but the matching gives the
    second of them to agent 1, far away."""
    landmarks = [[0.0, 0.0], [0.12, 0.0], [0.0, 0.5]]
    solved, reward, info = task_step(state_at([[0.06, 0.0], [0.9, 0.9], [0.0, 0.55]], landmarks))
    assert int(info["occupied"]) == 3 and not bool(info["success"]) and not bool(solved)
    np.testing.assert_allclose(reward, -(0.06 + 0.06 + 0.05), rtol=1e-5)


def test_collisions_cost_each_agent_involved():
    """Agents 0 and 1 overlap (0.08 < 2 x 0.05): one colliding pair, -1 to each of them."""
    solved, reward, info = task_step(state_at([[0.0, 0.0], [0.08, 0.0], [0.0, 0.5]]))
    distance = 0.0 + 0.42 + 0.0
    np.testing.assert_allclose(reward, [-distance - 1, -distance - 1, -distance], rtol=1e-5)
    assert float(info["collisions"]) == 1


def test_success_is_remembered_and_time_to_solve_stops():
    solved, _, info = task_step(state_at([[0.9, 0.9], [0.5, 0.0], [0.0, 0.5]], solved=True))
    assert not bool(info["success"]) and bool(solved) and not bool(info["time_to_solve"])


def test_observation_has_no_communication_channels():
    """Own velocity, own position, landmarks and other agents relative to self: 4N + 2."""
    agents = np.array([[0.05, 0.0], [0.5, 0.08], [0.0, 0.59]], np.float32)
    state = state_at(agents)
    obs = jax.jit(ENV.observe)(state, ENV.geometry(state, PARAMS), PARAMS)
    assert obs.shape == (3, 14) == (3, ENV.obs_dim)
    for i in range(3):
        others = np.delete(agents, i, axis=0) - agents[i]
        expected = np.concatenate([[0.1, 0.1], agents[i], (np.array(LANDMARKS) - agents[i]).ravel(), others.ravel()])
        np.testing.assert_allclose(obs[i], expected, atol=1e-6)


@pytest.fixture(scope="module")
def episodes():
    """32 scripted episodes: per step (play) and reduced (episode_metrics), the same runs."""
    key = jax.random.key(0)
    _, (_, running, _, info, _) = jax.jit(lambda k: play(envs.VecEnv(ENV, 32), "scripted", k))(key)
    metrics = jax.jit(episode_metrics(ENV, "scripted", 32))(key)
    random = jax.jit(episode_metrics(ENV, "random", 32))(key)
    return jax.device_get((running, info, metrics, random))


def test_episode_metrics_reduce_the_steps(episodes):
    running, info, metrics, _ = episodes
    assert running.all() and metrics["length"].tolist() == [25] * 32  # no episode ends early
    success = info["success"]  # [25 steps, 32 episodes]
    np.testing.assert_array_equal(metrics["success"], success.any(axis=0))
    first = np.where(success.any(axis=0), success.argmax(axis=0) + 1, 25)
    np.testing.assert_array_equal(metrics["time_to_solve"], first)
    np.testing.assert_allclose(metrics["distance"], info["distance"].mean(axis=0), rtol=1e-5)
    np.testing.assert_array_equal(metrics["collisions"], info["collisions"].sum(axis=0))


def test_scripted_policy_solves_what_random_does_not(episodes):
    _, _, scripted, random = episodes
    assert scripted["success"].mean() > 0.9 and random["success"].mean() == 0
    assert scripted["time_to_solve"].mean() < 20 and (random["time_to_solve"] == 25).all()
    assert scripted["distance"].mean() < 0.5 * random["distance"].mean()
