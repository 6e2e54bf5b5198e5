"""The chapter 4 swarm tasks: parity with mpe2's Formation and Line, rewards, success,
termination and catches on hand-built states, presets, episode metrics, scripted policies.

mpe2 is the version in requirements.lock (1.2), with the thesis's settings (comm-methods.md
section 6.2): `max_cycles=50`, `terminate_on_success=True`.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mpe2 import simple_formation_v2, simple_line_v2  # in the dev extra: a missing reference must fail, not skip
from mpe2.simple_line.simple_line import Scenario as LineScenario

import envs
from envs.core.wrappers import unwrapped
from envs.swarm import SwarmState
from envs.swarm.control import line_end

REFERENCES = {"formation_control": simple_formation_v2, "line_control": simple_line_v2}


@functools.cache
def compiled(name: str, n_agents: int, x64: bool = False):
    """(environment without auto-reset, jitted step, jitted scripted policy), built once per
    precision (a jitted function traces again under `jax.enable_x64`)."""
    env = envs.make(name, n_agents=n_agents, auto_reset=False)
    return env, jax.jit(env.step), jax.jit(env.scripted_actions)


def state_of(world, dtype) -> SwarmState:
    """mpe2's world as our state."""
    return SwarmState(
        agent_pos=jnp.asarray(np.stack([a.state.p_pos for a in world.agents]), dtype),
        agent_vel=jnp.asarray(np.stack([a.state.p_vel for a in world.agents]), dtype),
        landmark_pos=jnp.asarray(np.stack([lm.state.p_pos for lm in world.landmarks]), dtype),
        time=jnp.zeros((), jnp.int32),
    )


def run_parity(name: str, n_agents: int, seed: int, scripted: bool, x64: bool = False) -> int:
    """One whole episode of ours and mpe2's from mpe2's reset, the same discrete actions
    (random, or our scripted policy's): positions, velocities, observations, rewards,
    termination and truncation agree at every step, within 1e-9 in float64 and 1e-4 in
    float32. Returns the episode length."""
    reference = REFERENCES[name].parallel_env(N=n_agents, max_cycles=50, terminate_on_success=True)
    ref_obs, _ = reference.reset(seed=seed)
    world = reference.unwrapped.world
    env, step, policy = compiled(name, n_agents, x64)
    state = state_of(world, jnp.float64 if x64 else jnp.float32)
    tolerance = 1e-9 if x64 else 1e-4
    agents = reference.possible_agents
    np.testing.assert_allclose(env.observe(state), np.stack([ref_obs[a] for a in agents]), atol=tolerance)
    rng = np.random.default_rng(seed)
    for t in range(50):
        actions = np.asarray(policy(state)) if scripted else rng.integers(0, 5, n_agents)
        ref_obs, ref_reward, ref_terminated, ref_truncated, _ = reference.step(dict(zip(agents, actions)))
        obs, state, reward, done, info = step(jax.random.key(t), state, jnp.asarray(actions, jnp.int32))
        np.testing.assert_allclose(state.agent_pos, np.stack([a.state.p_pos for a in world.agents]), atol=tolerance)
        np.testing.assert_allclose(state.agent_vel, np.stack([a.state.p_vel for a in world.agents]), atol=tolerance)
        np.testing.assert_allclose(obs, np.stack([ref_obs[a] for a in agents]), atol=tolerance)
        np.testing.assert_allclose(reward, np.array([ref_reward[a] for a in agents]), atol=tolerance)
        assert bool(info["terminated"]) == all(ref_terminated.values()), t
        assert bool(info["truncated"]) == all(ref_truncated.values()), t
        if bool(done):
            return t + 1
    raise AssertionError("the episode did not end after 50 steps")


@pytest.mark.parametrize("n_agents", [3, 4, 10])
@pytest.mark.parametrize("name", ["formation_control", "line_control"])
def test_whole_episodes_match_mpe2(name, n_agents):
    """Random actions run to the time limit; our scripted policy's actions (fed to both)
    solve the task, so success termination is compared too. In float64 (mpe2's precision)
    the model is checked exactly (1e-9), for any seed. In float32, rounding amplified by
    contacts (the stiff softplus force) exceeded 1e-5 in 11 of 180 episodes tried (at most
    2.1e-5), and its size depends on how XLA compiles (LLVM's fused multiply-adds: the tests
    compile without them, conftest.py), so the float32 episodes, on fixed seeds, allow 1e-4
    (scripted episodes at N = 4 only, to save compiling the policy twice more)."""
    for x64 in (True, False):
        with jax.enable_x64(x64):
            assert run_parity(name, n_agents, seed=n_agents, scripted=False, x64=x64) == 50
            if x64 or n_agents == 4:
                assert run_parity(name, n_agents, seed=100 + n_agents, scripted=True, x64=x64) < 50


class ScriptedRandom:
    """mpe2's `np_random` with chosen draws: `uniform` returns them in order."""

    def __init__(self, draws):
        self.draws = list(draws)

    def uniform(self, low, high, size=None):
        return self.draws.pop(0)


def test_second_line_landmark_turns_as_mpe2_does():
    """`line_end` against mpe2's own reset loop, fed the same first landmark and angle:
    random ones, and first landmarks in the corners of their square, where most angles
    must turn."""
    rng = np.random.default_rng(0)
    starts = np.concatenate([rng.uniform(-0.25, 0.25, (200, 2)), np.array([[0.25, 0.25], [-0.25, 0.25], [0.25, -0.25]] * 20)])
    thetas = rng.uniform(0, 2 * np.pi, len(starts))
    scenario, world = LineScenario(), LineScenario().make_world(2)
    expected = []
    for start, theta in zip(starts, thetas):
        scenario.reset_world(world, ScriptedRandom([np.zeros(2), np.zeros(2), start, theta]))
        expected.append(world.landmarks[1].state.p_pos)
    ours = jax.jit(line_end)(jnp.asarray(starts.T, jnp.float32), jnp.asarray(thetas, jnp.float32), 1.25)
    np.testing.assert_allclose(ours.T, np.array(expected), atol=1e-5)


# --- hand-built states ----------------------------------------------------------------------------


def formation_state(offsets) -> SwarmState:
    """Four agents at rest on the formation's goal points around a landmark at (0.1, -0.2),
    agent i moved by offsets[i] along x."""
    centre = np.array([0.1, -0.2])
    angles = 0.3 + np.arange(4) * np.pi / 2
    pos = centre + 0.5 * np.stack([np.cos(angles), np.sin(angles)], axis=1) + np.stack([offsets, np.zeros(4)], axis=1)
    landmark = jnp.asarray(centre[None], jnp.float32)
    return SwarmState(jnp.asarray(pos, jnp.float32), jnp.zeros((4, 2)), landmark, jnp.zeros((), jnp.int32))


def noop_step(name, state):
    env, step, _ = compiled(name, state.agent_pos.shape[0])
    return step(jax.random.key(0), state, jnp.zeros(env.n_agents, jnp.int32))


def test_formation_reward_success_and_termination():
    # The goal points follow the agent of smallest angle; every agent on its point: solved.
    _, _, reward, done, info = noop_step("formation_control", formation_state([0.0, 0.0, 0.0, 0.0]))
    np.testing.assert_allclose(reward, 0.0, atol=1e-6)
    assert bool(done) and bool(info["terminated"]) and bool(info["success"]) and not bool(info["truncated"])
    # Within 0.05 is still success; the reward is -mean distance (the anchor moves with agent 0,
    # whose angle stays smallest: shifting agent 2 by 0.04 keeps the others on their points).
    _, _, reward, done, info = noop_step("formation_control", formation_state([0.0, 0.0, 0.04, 0.0]))
    np.testing.assert_allclose(reward, -0.01, atol=1e-6)
    assert bool(done) and bool(info["success"])
    _, _, reward, done, info = noop_step("formation_control", formation_state([0.0, 0.0, 0.06, 0.0]))
    np.testing.assert_allclose(reward, -0.015, atol=1e-6)
    np.testing.assert_allclose(info["distance"], 0.015, atol=1e-6)
    assert not bool(done) and not bool(info["success"])
    # Distances are clipped at 2 in the reward, not in the distance metric.
    _, _, reward, _, info = noop_step("formation_control", formation_state([0.0, 0.0, 3.0, 0.0]))
    np.testing.assert_allclose(reward, -2.0 / 4, atol=1e-5)
    np.testing.assert_allclose(info["distance"], 3.0 / 4, atol=1e-5)


def test_line_goal_points_and_matching():
    """Goal points evenly on the segment, both ends included, matched whatever the agents'
    order; two agents swapped across the line still find their points."""
    env, _, _ = compiled("line_control", 4)
    landmarks = jnp.array([[-0.2, 0.1], [0.8, 0.85]])
    goals = np.array([[-0.2, 0.1], [0.1333333, 0.35], [0.4666667, 0.6], [0.8, 0.85]])
    state = SwarmState(jnp.asarray(goals[[2, 0, 3, 1]], jnp.float32), jnp.zeros((4, 2)), landmarks, jnp.zeros((), jnp.int32))
    np.testing.assert_allclose(env.goal_points(state, env.default_params), goals, atol=1e-6)
    _, _, reward, done, info = noop_step("line_control", state)
    np.testing.assert_allclose(reward, 0.0, atol=1e-6)
    assert bool(done) and bool(info["success"])
    apart = state.replace(agent_pos=state.agent_pos + jnp.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.1]]))
    _, _, reward, done, _ = noop_step("line_control", apart)
    np.testing.assert_allclose(reward, -0.1 / 4, atol=1e-6)
    assert not bool(done)


def pack_state(spread: float) -> SwarmState:
    """Four agents at rest around a landmark at (0.3, 0.4), at distances 0.1, 0.1, 0.1 and
    `spread`."""
    angles = np.arange(4) * np.pi / 2
    radii = np.array([0.1, 0.1, 0.1, spread])
    pos = np.array([0.3, 0.4]) + radii[:, None] * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    return SwarmState(jnp.asarray(pos, jnp.float32), jnp.zeros((4, 2)), jnp.array([[0.3, 0.4]]), jnp.zeros((), jnp.int32))


def test_pack_catch_bonus_respawn_and_observation():
    env, step, _ = compiled("pack_control", 4)
    params = env.default_params
    hold = jnp.zeros(4, jnp.int32)
    # Every agent within the catch radius: caught, the bonus, the landmark respawns, no end.
    obs, state, reward, done, info = step(jax.random.key(0), pack_state(0.15), hold)
    np.testing.assert_allclose(reward, -(0.15 + (0.3 + 0.15) / 4) + params.catch_bonus, atol=1e-4)
    np.testing.assert_allclose(info["distance"], 0.15, atol=1e-5)
    assert bool(info["caught"]) and not bool(done)
    assert not np.allclose(state.landmark_pos, [[0.3, 0.4]]) and bool(jnp.all(jnp.abs(state.landmark_pos) <= 1))
    # The leaders see the new landmark; the members see zeros there, and the flag says who leads.
    relative = np.asarray(state.landmark_pos[0] - state.agent_pos)
    np.testing.assert_allclose(obs[:2, 4:6], relative[:2], atol=1e-6)
    np.testing.assert_array_equal(obs[2:, 4:6], 0.0)
    np.testing.assert_array_equal(obs[:, 6], [1, 1, 0, 0])
    np.testing.assert_allclose(obs[:, :4], np.concatenate([state.agent_vel, state.agent_pos], axis=1))
    # One agent outside: no catch, the landmark stays, only the shaping.
    _, state, reward, _, info = step(jax.random.key(0), pack_state(0.3), hold)
    np.testing.assert_allclose(reward, -(0.3 + 0.6 / 4), atol=1e-4)
    assert not bool(info["caught"])
    np.testing.assert_allclose(state.landmark_pos, [[0.3, 0.4]])


def test_observation_sizes_do_not_depend_on_n():
    for name, dim in (("formation_control", 6), ("line_control", 8), ("pack_control", 7)):
        for n in (3, 8):
            env = envs.make(name, n_agents=n, auto_reset=False)
            assert env.obs_dim == dim and jax.eval_shape(env.reset, jax.random.key(0))[0].shape == (n, dim)
    with pytest.raises(ValueError, match=r"pack_control: n_agents must be an integer in 3\.\.32"):
        envs.make("pack_control", n_agents=2)
    with pytest.raises(ValueError, match=r"line_control: length must be in \(0, 1.5\]"):
        envs.make("line_control", length=2.0)


def test_presets_are_the_team_sizes_of_table_4_1():
    """The sizes only: the preset errors are tested once, in test_make."""
    for name, basic, scalable in (("formation_control", 4, 10), ("line_control", 4, 10), ("pack_control", 4, 8)):
        assert envs.make(name, preset="basic").n_agents == basic == envs.make(name).n_agents
        assert envs.make(name, preset="scalable", max_steps=20).n_agents == scalable
    with pytest.raises(ValueError, match=r"pack_control: unknown preset 'large'; allowed: basic \(4 agents\), scalable \(8"):
        envs.make("pack_control", preset="large")


# --- episode metrics ---------------------------------------------------------------------------------


def test_time_to_solve_and_success_episode_values():
    """Two hand-built episodes under the no-op policy: one solved on its first step (time 1,
    success 1), one never (time max_steps, success 0)."""

    class Placed(type(envs.make("formation_control", auto_reset=False))):
        def reset_env(self, key, params, batch_shape):
            solved, off = formation_state([0.0] * 4), formation_state([0.0, 0.0, 0.3, 0.0])
            state = jax.tree.map(lambda *x: jnp.stack(x, axis=-1), solved, off)
            return self.observe(state), state

    env = Placed(params=envs.make("formation_control").default_params.replace(max_steps=7))
    metrics = envs.evaluate(env, jax.random.key(0), lambda key, obs, state: jnp.zeros((2, 4), jnp.int32), n_episodes=2)
    np.testing.assert_array_equal(metrics["time_to_solve"], [1, 7])
    np.testing.assert_array_equal(metrics["success"], [1, 0])
    np.testing.assert_allclose(metrics["distance"], [0.0, 0.3 / 4], atol=1e-6)


N_EPISODES = 16


@pytest.mark.parametrize("name", ["formation_control", "line_control", "pack_control"])
def test_scripted_policy_solves_what_random_does_not(name):
    """One evaluation (one compilation): the first half of the episodes scripted, the
    second half random."""
    env = envs.make(name)
    vec = envs.VecEnv(unwrapped(env), 2 * N_EPISODES)
    first_half = jnp.arange(2 * N_EPISODES)[:, None] < N_EPISODES

    def half_scripted(key, obs, state):
        return jnp.where(first_half, vec.scripted_actions(state), vec.sample_actions(key))

    metrics = envs.evaluate(env, jax.random.key(1), half_scripted, 2 * N_EPISODES)
    scripted = {key: value[:N_EPISODES] for key, value in metrics.items()}
    random = {key: value[N_EPISODES:] for key, value in metrics.items()}
    assert scripted["return"].mean() > random["return"].mean() + 20
    if name == "pack_control":  # the pack catches landmarks; a random pack never does
        assert scripted["caught"].mean() > 1.5 and random["caught"].sum() == 0
        assert scripted["distance"].mean() < 0.7 * random["distance"].mean()
        return
    assert scripted["success"].mean() > 0.9 and random["success"].sum() == 0
    np.testing.assert_array_equal(scripted["time_to_solve"], scripted["length"])
    assert scripted["time_to_solve"].mean() < 25 and (random["time_to_solve"] == 50).all()
