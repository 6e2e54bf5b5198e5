"""The communication methods' networks: MD-MADDPG's memory (hand-computed), its
ablations, its gradients; CommNet's averaging; MAAC's attention and objective."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marljax import algorithms, losses
from marljax.config import TrainConfig
from marljax.train import make_trainer

N, OBS, A = 2, 3, 5
SMALL = TrainConfig(algo="md_maddpg", n_agents=N, critic_hidden=(8,), actor_hidden=(8,)).replace(
    encoder_hidden=(4,), embedding_size=3, context_size=2, memory_size=3, action_hidden=(4,), attention_heads=2
)
MEMORY = SMALL.md_maddpg
NO_MASKS = {}


class Networks:
    """An algorithm's networks with N agents of OBS-wide observations: `init(key)` as before."""

    def __init__(self, name: str, **changes):
        config = SMALL.replace(algo=name, **changes)
        self.networks = algorithms.get(name).build(OBS, A, config, config.settings())

    def init(self, key):
        return self.networks.init(key, jnp.zeros((N, OBS)))

    def init_carry(self):
        return self.networks.init_carry(N, NO_MASKS)

    def step(self, actor, obs, carry, key=None, noise=0.0):
        return self.networks.step(actor, obs, carry, NO_MASKS, key, noise)

    def messages(self, actor, obs, carry):
        return self.networks.messages(actor, obs, carry, NO_MASKS)[2]

    def policy(self, actor, obs, context):
        return self.networks.policy(actor, obs, context, NO_MASKS)

    def q(self, critic, obs, joint):
        return self.networks.q(critic, obs, joint, NO_MASKS)

    def q_all(self, critic, obs, joint):
        return self.networks.q_all(critic, obs, joint, NO_MASKS)


def build(name: str, **changes) -> Networks:
    return Networks(name, **changes)


def sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


def hand_turn(p, obs, memory):
    """Eq. 3.1-3.7 for one agent, in numpy, from its parameter dictionary."""
    dense = lambda name, x: x @ np.asarray(p[name]["kernel"]) + np.asarray(p[name].get("bias", 0.0))  # noqa: E731
    e = np.maximum(dense("Dense_0", obs), 0.0)
    e = np.maximum(dense("embedding", e), 0.0)
    h = e @ np.asarray(p["context"]["kernel"])
    k = sigmoid(np.concatenate([e, h, memory]) @ np.asarray(p["read_gate"]["kernel"]))
    read = memory * k
    e_m = np.concatenate([e, memory])
    c = np.tanh(e_m @ np.asarray(p["candidate"]["kernel"]))
    g = sigmoid(e_m @ np.asarray(p["input_gate"]["kernel"]))
    f = sigmoid(e_m @ np.asarray(p["forget_gate"]["kernel"]))
    written = g * c + f * memory
    selector = p["action_selector"]
    x = np.concatenate([e, read, written])
    x = np.maximum(x @ np.asarray(selector["Dense_0"]["kernel"]) + np.asarray(selector["Dense_0"]["bias"]), 0.0)
    out = x @ np.asarray(selector["Dense_1"]["kernel"]) + np.asarray(selector["Dense_1"]["bias"])
    return out, read, written


def test_memory_step_matches_a_hand_computation_in_agent_order():
    networks = build("md_maddpg")
    actor, _ = networks.init(jax.random.key(0))
    obs = jax.random.normal(jax.random.key(1), (N, OBS))
    memory = jnp.array([0.5, -1.0, 2.0])
    out, read_memories, after = networks.step(actor, obs, memory)
    messages = networks.messages(actor, obs, memory)

    m = np.asarray(memory)
    for i in range(N):  # agent i reads what agent i - 1 wrote
        p = jax.tree.map(lambda x, i=i: np.asarray(x[i]), actor)["params"]
        np.testing.assert_allclose(read_memories[i], m, rtol=1e-5, atol=1e-6)
        hand_out, hand_read, m = hand_turn(p, np.asarray(obs[i]), m)
        np.testing.assert_allclose(out[i], hand_out, rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(messages["read"][i], hand_read, rtol=1e-4, atol=1e-6)
        np.testing.assert_allclose(messages["write"][i], m, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(after, m, rtol=1e-4, atol=1e-6)
    # The update's policy at the stored memories gives the step's outputs.
    np.testing.assert_allclose(networks.policy(actor, obs, read_memories), out, rtol=1e-5, atol=1e-6)


def test_without_write_every_agent_reads_the_initial_memory():
    networks = build("md_maddpg", memory_write=False)
    actor, _ = networks.init(jax.random.key(0))
    memory = networks.init_carry()
    for t in range(3):
        obs = jax.random.normal(jax.random.key(t), (N, OBS))
        _, read_memories, memory = networks.step(actor, obs, memory)
        np.testing.assert_array_equal(read_memories, np.zeros((N, MEMORY.memory_size)))
    np.testing.assert_array_equal(memory, np.zeros(MEMORY.memory_size))


@pytest.mark.parametrize("read", [True, False])
def test_without_read_the_action_ignores_the_memory(read):
    networks = build("md_maddpg", memory_read=read)
    actor, _ = networks.init(jax.random.key(0))
    obs = jax.random.normal(jax.random.key(1), (N, OBS))
    memories = jax.random.normal(jax.random.key(2), (N, MEMORY.memory_size))
    grad = jax.jacobian(lambda m: networks.policy(actor, obs, m))(memories)
    assert np.all(np.isfinite(grad))
    assert (np.abs(grad).max() > 1e-6) == read


def test_without_context_the_read_gate_sees_e_and_m_only():
    networks = build("md_maddpg", memory_context=False)
    actor, _ = networks.init(jax.random.key(0))
    params = actor["params"]
    assert "context" not in params
    embedding, memory = MEMORY.embedding_size, MEMORY.memory_size
    assert params["read_gate"]["kernel"].shape == (N, embedding + memory, memory)


def test_critic_gradients_reach_the_read_and_write_parameters():
    networks = build("md_maddpg")
    actor, critic = networks.init(jax.random.key(0))
    batch = 4
    obs = jax.random.normal(jax.random.key(1), (batch, N, OBS))
    memories = jax.random.normal(jax.random.key(2), (batch, N, MEMORY.memory_size))
    buffer_actions = jax.nn.one_hot(jnp.zeros((batch, N), int), A)

    def loss(params):
        out = networks.policy(params, obs, memories)
        joint = losses.own_action_replaced(buffer_actions, jax.nn.softmax(out))
        return jnp.sum(losses.actor_loss(networks.q(critic, obs, joint), out, 0.0))

    grads = jax.grad(loss)(actor)["params"]
    for name in ("context", "read_gate", "candidate", "input_gate", "forget_gate"):
        g = np.asarray(grads[name]["kernel"])
        assert np.all(np.isfinite(g)), name
        for agent in range(N):
            assert np.abs(g[agent]).max() > 0, (name, agent)


def test_memory_noise_changes_what_agents_read_and_is_refused_without_messages():
    networks = build("md_maddpg")
    actor, _ = networks.init(jax.random.key(0))
    obs = jax.random.normal(jax.random.key(1), (N, OBS))
    memory = networks.init_carry()
    _, clean, _ = networks.step(actor, obs, memory)
    _, noisy, _ = networks.step(actor, obs, memory, jax.random.key(3), 1.0)
    np.testing.assert_array_equal(clean[0], 0.0)  # the first agent reads the initial memory
    expected = jax.random.normal(jax.random.split(jax.random.key(3), N)[0], (MEMORY.memory_size,))
    np.testing.assert_allclose(noisy[0], expected, rtol=1e-6)  # ... plus the corruption
    assert not np.allclose(noisy[1], clean[1])
    trainer = make_trainer(SMALL.replace(algo="maddpg"))
    actor = trainer.init_actor(jax.random.key(0))
    with pytest.raises(ValueError, match="message_noise needs an algorithm"):
        trainer.greedy_policy(actor, message_noise=1.0)
    with pytest.raises(ValueError, match="message_noise must be >= 0"):
        make_trainer(SMALL).greedy_policy(None, message_noise=-1.0)


@pytest.mark.parametrize("agent_ids", [True, False])
def test_commnet_averages_the_other_agents_and_is_equivariant_only_without_agent_ids(agent_ids):
    networks = build("commnet", agent_ids=agent_ids)
    actor, _ = networks.init(jax.random.key(0))
    obs = jax.random.normal(jax.random.key(1), (3, N, OBS))
    out = networks.policy(actor, obs, ())
    swapped = networks.policy(actor, obs[:, ::-1], ())
    # With an agent id the shared network tells agents apart: swapping them changes what each does.
    # Without, it is permutation equivariant: swapping the observations swaps the outputs.
    assert np.allclose(swapped[:, ::-1], out, atol=1e-6) != agent_ids
    other = obs.at[:, 1].set(0.0)  # either way each output depends on the other's observation
    assert not np.allclose(networks.policy(actor, other, ())[:, 0], out[:, 0])


def test_maac_attends_to_the_others_only_and_its_q_is_the_taken_action():
    networks = build("maac")
    _, critic = networks.init(jax.random.key(0))
    obs = jax.random.normal(jax.random.key(1), (N, OBS))
    actions = jax.nn.one_hot(jnp.array([1, 3]), A)
    joint = losses.same_joint_action(actions[None])[0]
    q_all = networks.q_all(critic, obs, joint)
    np.testing.assert_allclose(networks.q(critic, obs, joint), jnp.sum(q_all * actions, -1), rtol=1e-6)
    # Agent 0's values do not depend on its own action (the baseline sums over it) but on agent 1's.
    own_changed = joint.at[0, 0].set(jax.nn.one_hot(4, A))
    np.testing.assert_allclose(networks.q_all(critic, obs, own_changed)[0], q_all[0], rtol=1e-6)
    other_changed = joint.at[0, 1].set(jax.nn.one_hot(0, A))
    assert not np.allclose(networks.q_all(critic, obs, other_changed)[0], q_all[0])


def test_soft_actor_loss_uses_the_counterfactual_baseline():
    logits = jnp.array([[[0.0, 1.0, -1.0]]])
    q_all = jnp.array([[[1.0, 2.0, 3.0]]])
    actions = jnp.array([[[0.0, 0.0, 1.0]]])
    pi = jax.nn.softmax(logits[0, 0])
    advantage = 3.0 - jnp.sum(pi * q_all[0, 0])
    expected_grad = -advantage * jax.grad(lambda z: jax.nn.log_softmax(z)[2])(logits[0, 0])
    grad = jax.grad(lambda z: losses.soft_actor_loss(z, actions, q_all, 0.0, 0.0)[0])(logits)[0, 0]
    np.testing.assert_allclose(grad, expected_grad, rtol=1e-5)


def test_maac_refuses_continuous_actions():
    with pytest.raises(ValueError, match="maac supports discrete actions only"):
        make_trainer(SMALL.replace(algo="maac", env="cn", continuous=True))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"memory_size": 0}, "memory_size must be an integer >= 1"),
        ({"encoder_hidden": ()}, "encoder_hidden must be a non-empty tuple"),
        ({"algo": "commnet", "comm_steps": 0}, "comm_steps must be an integer >= 1"),
        ({"algo": "maac", "attention_heads": 3}, "attention_heads \\(3\\) must divide"),
        ({"algo": "maac", "entropy_coef": -1.0}, "entropy_coef must be >= 0"),
        ({"algo": "maac", "share_params": True}, "share_params has no effect on maac .*: leave it False"),
    ],
)
def test_bad_communication_settings_are_refused(change, message):
    with pytest.raises(ValueError, match=message):
        make_trainer(SMALL.replace(**change))


def test_only_the_running_algorithms_settings_are_checked():
    # MAAC's heads must divide its critic width, which says nothing about a MADDPG critic's.
    make_trainer(SMALL.replace(algo="maddpg", critic_hidden=(64, 31)))
    with pytest.raises(ValueError, match="attention_heads \\(2\\) must divide the last critic layer \\(31\\)"):
        make_trainer(SMALL.replace(algo="maac", critic_hidden=(64, 31)))
