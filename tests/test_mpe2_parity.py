"""Step-by-step parity of Cooperative Navigation with mpe2.simple_spread_v4 (the MPE reference).

The mpe2 version is the one in requirements.lock (1.2). mpe2 1.2 renamed simple_spread_v3 to
_v4: the step is the same; v4 prefers termination over truncation when an episode's last
cycle succeeds, and simple_spread never succeeds (it has no terminal state), so its episodes
are truncated after max_cycles, as ours are.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mpe2 import simple_spread_v4  # in the dev extra: a missing reference must fail, not skip

import envs
from envs.navigation import NavigationState

N_AGENTS, N_STEPS, TOLERANCE = 3, 100, 1e-5


@pytest.mark.parametrize("continuous", [False, True], ids=["discrete", "continuous"])
@pytest.mark.parametrize("crowded", [False, True], ids=["spread", "crowded"])
def test_positions_observations_and_rewards_match_mpe2(continuous, crowded):
    reference = simple_spread_v4.parallel_env(N=N_AGENTS, local_ratio=0.5, max_cycles=N_STEPS, continuous_actions=continuous)
    reference.reset(seed=3)
    world = reference.unwrapped.world
    if crowded:  # start in contact, so that the softplus contact force is exercised
        for i, agent in enumerate(world.agents):
            agent.state.p_pos = np.array([0.1 * i, 0.05 * i])
    env = envs.make("cn", n_agents=N_AGENTS, continuous=continuous, auto_reset=False)
    state = NavigationState(
        agent_pos=jnp.asarray(np.stack([a.state.p_pos for a in world.agents]), jnp.float32),
        agent_vel=jnp.zeros((N_AGENTS, 2)),
        landmark_pos=jnp.asarray(np.stack([lm.state.p_pos for lm in world.landmarks]), jnp.float32),
        time=jnp.zeros((), jnp.int32),
    )
    step = jax.jit(env.step)
    rng = np.random.default_rng(0)
    collisions = 0.0
    for t in range(N_STEPS):
        if continuous:  # mpe2's 5-wide action a is the force (a[2] - a[1], a[4] - a[3])
            wide = rng.uniform(0, 1, (N_AGENTS, 5)).astype(np.float32)
            ours = jnp.asarray(np.stack([wide[:, 2] - wide[:, 1], wide[:, 4] - wide[:, 3]], axis=1))
        else:
            wide = rng.integers(0, 5, N_AGENTS)
            ours = jnp.asarray(wide, jnp.int32)
        actions = {name: wide[i] for i, name in enumerate(reference.agents)}
        ref_obs, ref_reward, ref_terminated, ref_truncated, _ = reference.step(actions)
        obs, state, reward, _, info = step(jax.random.key(0), state, ours)
        collisions += float(info["collisions"])
        agents = reference.possible_agents
        np.testing.assert_allclose(state.agent_pos, np.stack([a.state.p_pos for a in world.agents]), atol=TOLERANCE)
        np.testing.assert_allclose(state.agent_vel, np.stack([a.state.p_vel for a in world.agents]), atol=TOLERANCE)
        np.testing.assert_allclose(obs, np.stack([ref_obs[a] for a in agents]), atol=TOLERANCE)
        np.testing.assert_allclose(reward, np.array([ref_reward[a] for a in agents]), atol=TOLERANCE)
        assert bool(info["terminated"]) == any(ref_terminated.values()) == False  # noqa: E712
        assert bool(info["truncated"]) == all(ref_truncated.values()) == (t == N_STEPS - 1)
    if crowded:
        assert collisions > 0, "the crowded start should produce contacts"
