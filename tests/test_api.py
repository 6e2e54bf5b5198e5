"""API conformance of every registered environment: shapes, jit, vmap, retracing, layouts."""

import dataclasses
from typing import ClassVar

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs.core import particles
from envs.core.wrappers import unwrapped
from envs.navigation import CooperativeNavigation
from tests.env_names import NAMES


def batch_first(tree):
    return jax.tree.map(lambda x: jnp.moveaxis(x, -1, 0), tree)


@pytest.fixture(scope="module", params=NAMES)
def env(request):
    return envs.make(request.param)


def test_reset_and_step_shapes(env):
    key = jax.random.key(0)
    obs, state = jax.jit(env.reset)(key)
    n = env.n_agents
    assert obs.shape == (n, env.obs_dim) and obs.dtype == jnp.float32
    assert int(state.time) == 0
    actions = env.sample_actions(key)
    assert actions.shape == env.action_shape
    obs, state, reward, done, info = jax.jit(env.step)(key, state, actions)
    assert obs.shape == (n, env.obs_dim)
    assert reward.shape == (n,)
    assert done.shape == () and done.dtype == jnp.bool_
    assert set(env.metrics) | {"terminated", "truncated", "final_obs"} <= set(info)
    for name in set(env.metrics) | {"terminated", "truncated"}:
        assert info[name].shape == (), name
    assert info["final_obs"].shape == obs.shape
    assert bool(jnp.all(jnp.isfinite(obs))) and bool(jnp.all(jnp.isfinite(reward)))


def test_step_and_reset_trace_once(env):
    chex.clear_trace_counter()  # the counter is keyed by function, shared across parameters
    reset = jax.jit(chex.assert_max_traces(env.reset, n=1))
    step = jax.jit(chex.assert_max_traces(env.step, n=1))
    keys = jax.random.split(jax.random.key(1), 3)
    _, state = reset(keys[0])
    _, state = reset(keys[1])
    for key in keys:
        _, state, *_ = step(key, state, env.sample_actions(key))


def test_vmap_over_keys_gives_independent_environments(env):
    keys = jax.random.split(jax.random.key(2), 4)
    obs, states = jax.vmap(env.reset)(keys)
    assert obs.shape == (4, env.n_agents, env.obs_dim)
    assert len({tuple(np.asarray(p).ravel().round(6)) for p in states.agent_pos}) == 4
    actions = jax.vmap(env.sample_actions)(keys)
    obs, states, reward, done, _ = jax.jit(jax.vmap(env.step))(keys, states, actions)
    assert reward.shape == (4, env.n_agents) and done.shape == (4,)


def test_vmap_over_params(env):
    """Params are traced: a batch of two values of a parameter changes the step (agent sizes:
    who collides), and each element of the batch is the step under those params alone."""
    base = env.default_params
    # Waterworld's pursuers pass through each other (no collisions, as in PettingZoo): there a
    # batch of two sensor ranges, the second long enough for every ray to reach a wall.
    # The drones' collisions are pairs closer than d_safe, in a spawn square of side 9.
    waterworld = env.name == "waterworld"
    if waterworld:
        varied = base.replace(sensor_range=2.0)
    else:
        varied = base.replace(d_safe=20.0) if env.name.startswith("drones") else base.replace(agent_size=1.5)
    params = jax.tree.map(lambda *x: jnp.stack(x), base, varied)
    _, state = env.reset(jax.random.key(3))
    actions = jnp.zeros(env.action_shape, jnp.float32 if env.continuous else jnp.int32)
    step = jax.jit(jax.vmap(env.step, in_axes=(None, None, None, 0)))
    obs, _, reward, _, info = step(jax.random.key(4), state, actions, params)
    if waterworld:  # the wall readings: 1 on rays that reach no wall
        walls = obs[:, :, env.n_sensors : 2 * env.n_sensors]
        assert bool(jnp.any(walls[0] == 1)) and bool(jnp.all(walls[1] < 1))
    else:  # with size 1.5 every pair of agents in [-1, 1]^2 overlaps (every drone pair within 20)
        assert float(info["collisions"][1]) == env.n_agents * (env.n_agents - 1) / 2
    alone_obs, _, alone_reward, _, alone_info = jax.jit(env.step)(jax.random.key(4), state, actions, base)
    np.testing.assert_allclose(obs[0], alone_obs, atol=1e-6)
    np.testing.assert_allclose(reward[0], alone_reward, atol=1e-6)
    for name in env.metrics:
        np.testing.assert_allclose(info[name][0], alone_info[name], atol=1e-5, err_msg=name)


def test_vec_env_steps_like_vmapped_single_environments(env):
    """The same step in both layouts. One key drives VecEnv's batch, so a step that draws
    on every call (the drones' moving targets) runs deterministic here (static targets)."""
    raw = unwrapped(env)
    params = raw.default_params
    params = params.replace(target_step=0.0) if hasattr(params, "target_step") else params
    vec = envs.VecEnv(raw, 5)
    key = jax.random.key(5)
    obs, soa_state = vec.reset(key, params)
    actions = vec.sample_actions(key)
    v_obs, v_state, v_reward, v_done, v_info = jax.jit(vec.step)(key, soa_state, actions, params)
    keys = jax.random.split(key, 5)
    step = jax.vmap(raw.step, in_axes=(0, 0, 0, None))
    m_obs, m_state, m_reward, m_done, m_info = jax.jit(step)(keys, batch_first(soa_state), actions, params)
    np.testing.assert_allclose(v_obs, m_obs, atol=1e-6)
    np.testing.assert_allclose(v_reward, m_reward, atol=1e-6)
    np.testing.assert_array_equal(v_done, m_done)
    for a, b in zip(jax.tree.leaves(batch_first(v_state)), jax.tree.leaves(m_state)):
        np.testing.assert_allclose(a, b, atol=1e-6)
    for name in env.metrics:
        np.testing.assert_allclose(v_info[name], m_info[name], atol=1e-5, err_msg=name)


@pytest.mark.parametrize("name", ["po_cn", "sync_cn", "sequential_cn", "swapping_cn"])
def test_vec_env_follows_vmapped_environments_over_an_episode(name):
    """100 scripted steps in both layouts: phases, visits and swap targets agree. (Three
    agents in contact are chaotic: there float reassociation grows, so two agents.)"""
    raw = unwrapped(envs.make(name))
    vec = envs.VecEnv(raw, 8)
    _, soa_state = vec.reset(jax.random.key(12))

    @jax.jit
    def both(soa_state):
        def body(carry, _):
            soa, single = carry
            _, soa, soa_reward, _, soa_info = vec.step(jax.random.key(0), soa, vec.scripted_actions(soa))
            actions = jax.vmap(raw.scripted_actions)(single)
            _, single, reward, _, info = jax.vmap(raw.step)(jax.random.split(jax.random.key(0), 8), single, actions)
            keys = [k for k in ("phase", "occupied") if k in info]
            return (soa, single), (soa_reward, reward, [soa_info[k] for k in keys], [info[k] for k in keys])

        return jax.lax.scan(body, (soa_state, batch_first(soa_state)), None, 100)

    (soa, single), (soa_reward, reward, soa_counts, counts) = both(soa_state)
    for a, b in zip(soa_counts, counts):  # phase (variants) and occupied landmarks, step by step
        np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(soa_reward, reward, atol=1e-4)
    for a, b in zip(jax.tree.leaves(batch_first(soa)), jax.tree.leaves(single)):
        np.testing.assert_allclose(a, b, atol=1e-4)
    assert int(counts[0].max()) == 2  # the episodes got somewhere: a phase or both landmarks


def test_auto_reset_starts_a_new_episode_at_the_time_limit(env):
    short = envs.make(env.name, max_steps=3)
    step = jax.jit(short.step)
    _, state = short.reset(jax.random.key(6))
    start = state.agent_pos
    hold = jnp.zeros(short.action_shape, jnp.float32 if short.continuous else jnp.int32)
    for t in range(3):
        obs, state, _, done, info = step(jax.random.key(7 + t), state, hold)
    assert bool(done) and bool(info["truncated"]) and not bool(info["terminated"])
    assert int(state.time) == 0
    assert not np.allclose(state.agent_pos, start)
    assert not np.allclose(obs, info["final_obs"])


def test_vec_env_resets_only_finished_environments():
    vec = envs.VecEnv(envs.make("cn", max_steps=2), 3)
    _, state = vec.reset(jax.random.key(8))
    state = state.replace(time=jnp.array([0, 1, 0]))  # environment 1 reaches the limit first
    before = state.agent_pos
    obs, state, _, done, _ = jax.jit(vec.step)(jax.random.key(9), state, vec.sample_actions(jax.random.key(10)))
    np.testing.assert_array_equal(done, [False, True, False])
    np.testing.assert_array_equal(state.time, [1, 0, 1])
    assert not np.allclose(state.agent_pos[..., 1], before[..., 1] + 0.0, atol=0.05)


@pytest.mark.parametrize("name", NAMES)
def test_continuous_actions(name):
    env = envs.make(name, continuous=True)
    key = jax.random.key(11)
    _, state = env.reset(key)
    actions = env.sample_actions(key)
    assert actions.shape == (env.n_agents, 2) and env.action_size == 2
    obs, state, reward, _, _ = jax.jit(env.step)(key, state, actions)
    assert obs.shape == (env.n_agents, env.obs_dim) and bool(jnp.all(jnp.isfinite(reward)))


def test_any_number_of_agents():
    for n in (1, 2, 6):
        env = envs.make("cn", n_agents=n)
        obs, state = env.reset(jax.random.key(n))
        assert obs.shape == (n, 6 * n) == (n, env.obs_dim)  # 18 for 3 agents, as mpe2
        obs, *_ = jax.jit(env.step)(jax.random.key(0), state, env.sample_actions(jax.random.key(1)))
        assert obs.shape == (n, env.obs_dim)


def test_the_template_describes_actions_and_masks(env):
    """What a learner reads statically: the discrete action set (MPE's five, which the
    drones name as the thesis does) decides `action_size` and the sampled range; the masks
    an environment names are in its `info` after a step, equal to `masks_of` the new state."""
    raw = unwrapped(env)
    if raw.continuous:
        assert raw.action_size == 2
    else:
        assert len(raw.action_names) == raw.action_size == 5
        actions = np.asarray(raw.sample_actions(jax.random.key(0), (1000,)))
        assert set(np.unique(actions)) == set(range(raw.action_size))
    key = jax.random.key(1)
    _, state = raw.reset(key)
    _, state, _, _, info = jax.jit(raw.step)(key, state, raw.sample_actions(key))
    masks = raw.masks_of(state)
    assert set(masks) == set(raw.masks) <= {"active", "visible"}
    for name, mask in masks.items():
        assert mask.dtype == jnp.bool_ and mask.shape[0] == raw.n_agents
        np.testing.assert_array_equal(mask, info[name])


@dataclasses.dataclass(frozen=True)
class ActiveCN(CooperativeNavigation):
    """CN that reports `info["active"]`: agent 0 drops out once the episode is two steps old."""

    name: ClassVar[str] = "active_cn"
    masks: ClassVar[tuple[str, ...]] = ("active",)

    def step_env(self, key, state, actions, params):
        obs, state, reward, terminated, info = super().step_env(key, state, actions, params)
        agent = particles.trailing(jnp.arange(self.n_agents), 1 + state.time.ndim)  # [N, *1]
        active = (agent != 0) | (state.time < 2)  # [N, *B]
        return obs, state, jnp.where(active, reward, 0.0), terminated, {**info, "active": active}


@dataclasses.dataclass(frozen=True)
class MasklessCN(CooperativeNavigation):
    name: ClassVar[str] = "maskless_cn"
    masks: ClassVar[tuple[str, ...]] = ("visible",)


def test_per_agent_masks_pass_through_the_wrappers():
    """`info["active"]` is `[N]` for one environment and `[B, N]` from VecEnv; with
    auto-reset it describes the finished episode's last step, like final_obs."""
    env = ActiveCN(params=CooperativeNavigation.params_type(max_steps=3))
    key = jax.random.key(0)
    _, state = env.reset(key)
    _, _, _, _, info = env.step(key, state, env.sample_actions(key))
    assert info["active"].shape == (3,) and info["active"].dtype == jnp.bool_
    vec = envs.VecEnv(envs.AutoReset(env), 4)
    _, state = vec.reset(key)
    step = jax.jit(vec.step)
    for t in range(3):
        _, state, reward, done, info = step(jax.random.key(t), state, vec.sample_actions(jax.random.key(t)))
    assert info["active"].shape == (4, 3) and bool(jnp.all(done)) and vec.masks == ("active",)
    np.testing.assert_array_equal(info["active"][:, 0], False)  # the last step of the finished episodes
    np.testing.assert_array_equal(reward[:, 0], 0.0)
    with pytest.raises(ValueError, match=r"maskless_cn: masks names \['visible'\], but step_env's info has no such entry"):
        MasklessCN().step(key, MasklessCN().reset(key)[1], jnp.zeros(3, jnp.int32))
