"""CDC (chapter 4): eq. 4.1-4.7 against a numpy hand computation, its ablations, the LSTM
critic (eq. 4.10), other team sizes, and learning Formation Control."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from marljax import losses
from marljax.algorithms import cdc
from marljax.config import TrainConfig
from marljax.train import make_trainer
from tests.test_heat_kernel import reference_stable

SMALL = cdc.CDCSettings(cdc_hidden=(8,), message_size=4, lstm_size=8)


def numpy_mlp(params: dict, x: np.ndarray) -> np.ndarray:
    """flax's MLP (ReLU hidden layers, linear output) by hand."""
    layers = [params[name] for name in sorted(params, key=lambda name: int(name.split("_")[1]))]
    for layer in layers[:-1]:
        x = np.maximum(x @ np.asarray(layer["kernel"]) + np.asarray(layer["bias"]), 0)
    return x @ np.asarray(layers[-1]["kernel"]) + np.asarray(layers[-1]["bias"])


def test_messages_and_actions_equal_a_hand_computation_for_three_agents():
    with jax.enable_x64(True):
        actor = cdc.CDCActor(SMALL, 5)
        obs = jax.random.normal(jax.random.key(0), (3, 6), jnp.float64)
        params = jax.jit(actor.init)(jax.random.key(1), obs)
        out, weights, edges = jax.jit(actor.apply)(params, obs)
        p = params["params"]
        o = np.asarray(obs)
        pairs = np.concatenate([np.repeat(o[:, None], 3, 1), np.repeat(o[None], 3, 0)], -1)  # [u, v] = [o_u, o_v]
        c = numpy_mlp(p["phi_c"], pairs)
        c = (c + c.transpose(1, 0, 2)) / 2  # eq. 4.1: c_uv = c_vu
        s = 1 / (1 + np.exp(-numpy_mlp(p["phi_s"], c)[..., 0]))  # eq. 4.2
        h, _ = reference_stable(s, SMALL.grid_step, SMALL.grid_points, SMALL.heat_threshold)  # eq. 4.3-4.5
        m = np.einsum("uv,uvc->uc", h, c)  # eq. 4.6
        np.testing.assert_allclose(np.asarray(edges), s, atol=1e-12)
        np.testing.assert_allclose(np.asarray(weights), h, atol=1e-10)
        np.testing.assert_allclose(np.asarray(out), numpy_mlp(p["phi_pi"], m), atol=1e-10)  # eq. 4.7


def test_the_graph_is_symmetric_and_self_pairs_are_a_setting():
    obs = jax.random.normal(jax.random.key(2), (5, 6))
    actor = cdc.CDCActor(SMALL, 5)
    params = jax.jit(actor.init)(jax.random.key(3), obs)
    _, weights, edges = jax.jit(actor.apply)(params, obs)
    np.testing.assert_allclose(edges, edges.T, atol=1e-6)
    np.testing.assert_allclose(weights, weights.T, atol=1e-5)
    assert bool(jnp.all(jnp.diagonal(weights) > 0))
    no_self = cdc.CDCActor(cdc.CDCSettings(cdc_hidden=(8,), message_size=4, self_pairs=False), 5)
    _, weights, edges = jax.jit(no_self.apply)(params, obs)
    assert bool(jnp.all(jnp.diagonal(edges) == 0)) and bool(jnp.all(jnp.diagonal(weights) == 0))


def test_ablations_weight_messages_as_section_4_6_says():
    obs = jax.random.normal(jax.random.key(4), (4, 6))
    base = cdc.CDCActor(SMALL, 5)
    params = jax.jit(base.init)(jax.random.key(5), obs)
    weights = {
        name: jax.jit(cdc.CDCActor(cdc.CDCSettings(cdc_hidden=(8,), message_size=4, aggregation=name), 5).apply)(params, obs)[1]
        for name in ("softmax", "mean", "nearest")
    }
    np.testing.assert_allclose(jnp.sum(weights["softmax"], axis=-1), 1.0, rtol=1e-6)
    np.testing.assert_allclose(weights["mean"], (1 - np.eye(4)) / 3)
    position = np.asarray(obs[:, cdc.POSITION])
    distance = np.linalg.norm(position[:, None] - position[None], axis=-1) + np.diag([np.inf] * 4)
    for u in range(4):
        nearest = set(np.argsort(distance[u])[:2])
        assert set(np.flatnonzero(np.asarray(weights["nearest"][u]))) == nearest
        np.testing.assert_allclose(np.asarray(weights["nearest"][u])[list(nearest)], 0.5)
    # "none": MADDPG's actor on the agent's own observation (figure 4.10's MADDPG + LSTM critic).
    alone = cdc.CDCActor(cdc.CDCSettings(cdc_hidden=(8,), aggregation="none"), 5)
    params, apply = jax.jit(alone.init)(jax.random.key(6), obs), jax.jit(alone.apply)
    out = apply(params, obs)[0]
    moved = apply(params, obs.at[1:].add(3.0))[0]
    np.testing.assert_array_equal(out[0], moved[0])


def test_inactive_agents_neither_send_nor_receive():
    obs = jax.random.normal(jax.random.key(7), (4, 6))
    actor = cdc.CDCActor(SMALL, 5)
    params, apply = jax.jit(actor.init)(jax.random.key(8), obs), jax.jit(actor.apply)
    active = jnp.array([True, True, False, True])
    out, weights, edges = apply(params, obs, active)
    assert bool(jnp.all(weights[2] == 0)) and bool(jnp.all(weights[:, 2] == 0)) and bool(jnp.all(edges[:, 2] == 0))
    # The others act as if agent 2 were not there.
    rest = jnp.array([0, 1, 3])
    alone, _, _ = apply(params, obs[rest])
    np.testing.assert_allclose(out[rest], alone, rtol=1e-5, atol=1e-6)


def test_lstm_critic_reads_the_agents_in_order_and_skips_inactive_ones():
    critic = cdc.SequenceCritic(8)
    obs = jax.random.normal(jax.random.key(9), (2, 4, 6))
    joint = jax.nn.one_hot(jax.random.randint(jax.random.key(10), (2, 3, 4), 0, 5), 5)  # 3 joint actions
    params, apply = jax.jit(critic.init)(jax.random.key(11), obs[0], joint[0]), jax.jit(critic.apply)
    q = apply(params, obs, joint)
    assert q.shape == (2, 3)
    swapped = apply(params, obs[:, ::-1], joint[..., ::-1, :])
    assert not np.allclose(q, swapped)  # a sequence model: the order is part of the input
    active = jnp.array([True, False, True, True])
    masked = apply(params, obs, joint, jnp.broadcast_to(active, (2, 4)))
    keep = jnp.array([0, 2, 3])
    np.testing.assert_allclose(masked, apply(params, obs[:, keep], joint[..., keep, :]), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("shared", [True, False])
def test_q_same_equals_q_of_the_repeated_joint_action(shared):
    config = TrainConfig(env="formation_control", algo="cdc", n_agents=3).replace(
        cdc_hidden=(8,), message_size=4, lstm_size=8, shared_critic=shared
    )
    trainer = make_trainer(config)
    obs = jax.random.normal(jax.random.key(12), (2, 3, 6))
    actions = jax.nn.one_hot(jnp.array([[0, 1, 2], [3, 4, 0]]), 5)
    networks = trainer.networks
    _, critic = jax.jit(networks.init)(jax.random.key(13), obs[0])
    repeated = jnp.broadcast_to(actions[:, None], (2, 3, 3, 5))
    both = jax.jit(lambda critic: (networks.q_same(critic, obs, actions, {}), networks.q(critic, obs, repeated, {})))
    np.testing.assert_allclose(*both(critic), rtol=1e-6)
    assert trainer.networks.critic_per_agent == (not shared)


def test_the_shared_prefix_policy_gradient_equals_q_of_the_replaced_joint_actions():
    # CDC's eq. 3.9 rows read the buffer's common prefix once; values and gradients must be
    # those of the N full sequences, with and without inactive agents.
    n_agents = 4
    config = TrainConfig(env="formation_control", algo="cdc", n_agents=n_agents).replace(
        cdc_hidden=(8,), message_size=4, lstm_size=8
    )
    networks = make_trainer(config).networks
    keys = jax.random.split(jax.random.key(14), 4)
    obs = jax.random.normal(keys[0], (3, n_agents, 6))
    buffer = jax.nn.one_hot(jax.random.randint(keys[1], (3, n_agents), 0, 5), 5)
    policy = jax.nn.softmax(jax.random.normal(keys[2], (3, n_agents, 5)))
    _, critic = jax.jit(networks.init)(keys[3], obs[0])
    for masks in ({}, {"active": jnp.arange(n_agents) != 1}):

        def loss(critic, policy, route):
            return jnp.sum(jnp.sin(route(critic, policy)))

        def shared_prefix(critic, policy, masks=masks):
            return networks.q_own_replaced(critic, obs, buffer, policy, masks)

        def full_rows(critic, policy, masks=masks):
            return networks.q(critic, obs, losses.own_action_replaced(buffer, policy), masks)

        values = jax.jit(lambda critic, policy: (shared_prefix(critic, policy), full_rows(critic, policy)))
        np.testing.assert_allclose(*values(critic, policy), rtol=1e-5, atol=1e-6)
        gradient = jax.jit(jax.grad(loss, argnums=(0, 1)), static_argnums=2)
        ours, theirs = (gradient(critic, policy, route) for route in (shared_prefix, full_rows))
        jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-6), ours, theirs)


def test_bad_settings_are_refused_with_what_is_allowed():
    base = TrainConfig(env="formation_control", algo="cdc", n_agents=3)
    for changes, message in [
        ({"grid_points": 1}, "grid_points must be >= 2"),
        ({"grid_step": 0.0}, "grid_step must be > 0"),
        ({"heat_threshold": -0.1}, "heat_threshold must be > 0"),
        ({"aggregation": "median"}, "aggregation must be"),
        ({"symmetric": False}, "needs heat_kernel_method='expm'"),
    ]:
        with pytest.raises(ValueError, match=message):
            make_trainer(base.replace(**changes))


# --- training -------------------------------------------------------------------------------
@pytest.mark.slow  # make test has CDC trained at 3 run at 6 (tests/test_conformance.py)
def test_parameters_trained_with_4_agents_run_with_3_to_8():
    """The ends of the range (each team size compiles its own evaluation); the slow chapter 4
    test of table 4.3 runs CDC trained with 4 with every size from 3 to 8."""
    config = TrainConfig(
        env="formation_control", algo="cdc", n_agents=4, total_steps=1_500, learning_starts=500, eval_every=1_000
    ).replace(buffer_size=2_000, batch_size=32, eval_episodes=2, cdc_hidden=(8,), message_size=4, lstm_size=8, grid_points=20)
    trainer = make_trainer(config)
    assert trainer.learner.algorithm.agent_count_free(config, config.settings())
    state, _ = jax.jit(trainer.train)(jax.random.key(0))
    for n in (3, 8):
        env = envs.make("formation_control", n_agents=n)
        metrics = jax.jit(lambda actor, key, env=env: trainer.evaluate(actor, key, 2, env=env))(state.actor, jax.random.key(n))
        assert metrics["return"].shape == (2,) and np.all(np.isfinite(metrics["return"])), n


# 4,000 episodes of 50 steps, section 4.3.2's networks and rates, minibatches of 128: about 6
# minutes here. Measured once with the "eigh" heat kernel (equal values, other rounding): the
# greedy return left the untrained -82 between 60,000 and 80,000 frames and was -20.9 at the
# end, against random -43.5 and scripted -4.1.
LEARNING = TrainConfig(
    env="formation_control",
    algo="cdc",
    n_agents=4,
    total_steps=200_500,
    learning_starts=500,
    eval_every=20_000,
    buffer_size=200_000,
    batch_size=128,
    eval_episodes=20,
)
N_EPISODES = 200


@pytest.mark.slow
def test_cdc_beats_random_on_formation_control():
    """40% of the way from the random policy's return to the scripted one's (an untrained
    greedy policy is far below random: it drives every agent the same way)."""
    trainer = make_trainer(LEARNING)
    state, metrics = jax.jit(trainer.train)(jax.random.key(0))
    env = envs.make("formation_control", n_agents=4)
    random = envs.evaluate(env, jax.random.key(1), "random", N_EPISODES)["return"].mean()
    scripted = envs.evaluate(env, jax.random.key(1), "scripted", N_EPISODES)["return"].mean()
    learned = jax.jit(lambda actor, key: trainer.evaluate(actor, key, N_EPISODES))(state.actor, jax.random.key(1))
    bar = random + 0.4 * (scripted - random)
    assert np.all(np.asarray(metrics["finite"]))
    assert learned["return"].mean() > bar, (float(learned["return"].mean()), float(bar), float(random), float(scripted))
