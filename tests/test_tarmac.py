"""TarMAC: one step against a numpy hand computation for three agents, inactive senders,
and the delayed messages' gradient reaching the senders' key and value heads."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marljax.algorithms import tarmac
from marljax.config import TrainConfig
from marljax.train import make_trainer

SETTINGS = tarmac.TarMACSettings(key_size=4, value_size=3)
HIDDEN = (8, 6)


def dense(params: dict, x: np.ndarray) -> np.ndarray:
    return x @ np.asarray(params["kernel"]) + np.asarray(params["bias"])


def numpy_step(params: dict, obs: np.ndarray, keys: np.ndarray, values: np.ndarray):
    """The module docstring's equations, written out for every agent i in turn."""
    p = params["params"]
    n = obs.shape[0]
    logits, sent_keys, sent_values, weights = [], [], [], np.zeros((n, n))
    for i in range(n):
        e = np.maximum(dense(p["Dense_0"], obs[i]), 0.0)
        q = dense(p["query"], e)
        scores = np.array([q @ keys[j] / np.sqrt(SETTINGS.key_size) for j in range(n)])
        weights[i] = np.exp(scores - scores.max()) / np.exp(scores - scores.max()).sum()
        heard = sum(weights[i, j] * values[j] for j in range(n))
        h = np.maximum(dense(p["hidden"], np.concatenate([e, heard])), 0.0)
        logits.append(dense(p["action"], h))
        sent_keys.append(dense(p["key"], h))
        sent_values.append(dense(p["value"], h))
    return np.array(logits), np.array(sent_keys), np.array(sent_values), weights


def test_one_step_equals_a_hand_computation_for_three_agents():
    agent = tarmac.TarMACAgent(HIDDEN, SETTINGS, 5)
    k = jax.random.split(jax.random.key(0), 4)
    obs = jax.random.normal(k[0], (3, 7))
    received = (jax.random.normal(k[1], (3, 4)), jax.random.normal(k[2], (3, 3)))
    params = jax.jit(agent.init)(k[3], obs, received)
    logits, (keys, values), weights = jax.jit(agent.apply)(params, obs, received)
    expected = numpy_step(params, np.asarray(obs), *map(np.asarray, received))
    for ours, theirs in zip((logits, keys, values, weights), expected):
        np.testing.assert_allclose(ours, theirs, rtol=1e-5, atol=1e-6)
    assert np.all(np.asarray(weights)[np.eye(3, dtype=bool)] > 0)  # each agent hears itself too


def test_inactive_senders_get_no_weight_and_no_messages_are_heard_as_zero():
    agent = tarmac.TarMACAgent(HIDDEN, SETTINGS, 5)
    obs = jax.random.normal(jax.random.key(1), (3, 7))
    received = (jax.random.normal(jax.random.key(2), (3, 4)), jax.random.normal(jax.random.key(3), (3, 3)))
    params = jax.jit(agent.init)(jax.random.key(4), obs, received)
    _, _, weights = agent.apply(params, obs, received, jnp.array([True, False, True]))
    np.testing.assert_array_equal(np.asarray(weights)[:, 1], 0.0)
    np.testing.assert_allclose(np.asarray(weights).sum(-1), 1.0, rtol=1e-6)
    # Nothing was sent before the first step: zero keys and values, so every agent hears 0.
    silent = tarmac.no_messages(SETTINGS, 3)
    logits, _, _ = agent.apply(params, obs, silent)
    alone = numpy_step(params, np.asarray(obs), np.zeros((3, 4)), np.zeros((3, 3)))[0]
    np.testing.assert_allclose(logits, alone, rtol=1e-5, atol=1e-6)


def test_the_delayed_messages_train_the_senders_key_and_value_heads():
    # The learner recomputes the messages of t - 1 from the stored (o^{t-1}, m^{t-2}); the
    # gradient of the actions at t must reach W_k and W_v through them.
    config = TrainConfig(env="formation_control", algo="tarmac", n_agents=3).replace(
        actor_hidden=HIDDEN, critic_hidden=(8,), key_size=4, value_size=3
    )
    networks = make_trainer(config).networks
    obs = jax.random.normal(jax.random.key(5), (2, 3, 6))
    actor, _ = networks.init(jax.random.key(6), obs[0])
    step = jax.jit(lambda actor, obs, carry: networks.step(actor, obs, carry, {}))
    _, context, carry = step(actor, obs[0], networks.init_carry(3, {}))
    _, context, _ = step(actor, obs[1], carry)  # the second step hears the first's messages

    def actions(actor):
        return jnp.sum(jnp.sin(networks.policy(actor, obs[1], context, {})))

    grads = jax.jit(jax.grad(actions))(actor)["params"]
    for head in ("key", "value", "query"):
        assert float(jnp.abs(grads[head]["kernel"]).sum()) > 0, head


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"key_size": 0}, "key_size must be an integer >= 1"),
        ({"value_size": 0}, "value_size must be an integer >= 1"),
        ({"actor_hidden": ()}, "actor_hidden must be a non-empty tuple"),
    ],
)
def test_bad_settings_are_refused_with_what_is_allowed(changes, message):
    config = TrainConfig(env="formation_control", algo="tarmac", n_agents=3).replace(**changes)
    with pytest.raises(ValueError, match=message):
        make_trainer(config)
