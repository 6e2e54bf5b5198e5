"""Intention Sharing: one step against a numpy hand computation for three agents (the models'
imagined step, the attention over the steps, the messages read in each receiver's order),
inactive senders, corrupted messages, the messages' gradient reaching the senders' attention
heads, and the models trained by their own losses only."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marljax import objectives
from marljax.algorithms import intention_sharing
from marljax.config import TrainConfig
from marljax.train import make_trainer

SETTINGS = intention_sharing.IntentionSharingSettings(intention_size=3, trajectory_key_size=4, model_hidden=(7,))
CONFIG = TrainConfig(env="formation_control", algo="intention_sharing", n_agents=3).replace(
    actor_hidden=(8, 6), critic_hidden=(8,), intention_size=3, trajectory_key_size=4, model_hidden=(7,)
)
N, D, A = 3, 6, 5  # Formation Control: 6 observations, 5 discrete actions


def mlp(params: dict, x: np.ndarray) -> np.ndarray:
    """flax's Dense_0 .. Dense_k with ReLU between them."""
    layers = [params[f"Dense_{k}"] for k in range(len(params))]
    for layer in layers[:-1]:
        x = np.maximum(x @ np.asarray(layer["kernel"]) + np.asarray(layer["bias"]), 0.0)
    return x @ np.asarray(layers[-1]["kernel"]) + np.asarray(layers[-1]["bias"])


def softmax(x: np.ndarray) -> np.ndarray:
    e = np.exp(x - x.max())
    return e / e.sum()


def numpy_step(actor: dict, obs: np.ndarray, active: np.ndarray):
    """The module docstring's equations with H = 1, for every agent i in turn."""
    am = actor["action_model"]["params"]["MLP_0"]
    f = actor["environment_model"]["params"]
    p = actor["agent"]["params"]
    messages, weights, encodings = np.zeros((N, 3)), np.zeros((N, 2)), []
    for i in range(N):
        predicted = softmax_rows(mlp(am, obs[i]).reshape(N, A))  # own first, then the others
        imagined = obs[i] + mlp(f, np.concatenate([obs[i], predicted.reshape(-1)]))
        intended_there = softmax_rows(mlp(am, imagined).reshape(N, A))[0]
        steps = np.stack([np.concatenate([obs[i], predicted[0]]), np.concatenate([imagined, intended_there])])
        e = np.maximum(obs[i] @ np.asarray(p["encoder"]["kernel"]) + np.asarray(p["encoder"]["bias"]), 0.0)
        query = e @ np.asarray(p["query"]["kernel"])
        keys = steps @ np.asarray(p["key"]["kernel"])
        weights[i] = softmax(keys @ query / np.sqrt(4))
        messages[i] = np.tanh(weights[i] @ (steps @ np.asarray(p["value"]["kernel"]))) * active[i]
        encodings.append(e)
    logits = []
    for i in range(N):
        order = [i] + [j for j in range(N) if j != i]
        logits.append(mlp(p["pi"], np.concatenate([encodings[i], *messages[order]])))
    return np.array(logits), messages, weights


def softmax_rows(x: np.ndarray) -> np.ndarray:
    return np.stack([softmax(row) for row in x])


@pytest.fixture(scope="module")
def networks():
    return intention_sharing.build(D, A, CONFIG, SETTINGS)


@pytest.fixture(scope="module")
def actor(networks):
    obs = jax.random.normal(jax.random.key(0), (N, D))
    return jax.jit(networks.init)(jax.random.key(1), obs)[0]


@pytest.mark.parametrize("active", [None, np.array([True, False, True])])
def test_one_step_equals_a_hand_computation_for_three_agents(networks, actor, active):
    obs = jax.random.normal(jax.random.key(2), (N, D))
    masks = {} if active is None else {"active": jnp.asarray(active)}
    out, _, sent = jax.jit(networks.messages)(actor, obs, (), masks)
    expected = numpy_step(actor, np.asarray(obs), np.ones(N) if active is None else active)
    for ours, theirs in zip((out, sent["message"], sent["weights"]), expected):
        np.testing.assert_allclose(ours, theirs, rtol=1e-5, atol=1e-6)
    assert np.all(np.asarray(sent["weights"]) > 0)  # the current step and the imagined one both count
    if active is not None:
        np.testing.assert_array_equal(np.asarray(sent["message"])[1], 0.0)  # an inactive agent sends nothing


def test_the_messages_train_the_senders_attention_and_not_the_models(networks, actor):
    # The same-step messages: agent 0's action depends on agents 1 and 2's trajectories
    # through their messages, so W_k, W_v and W_q get a gradient from it; the imagined steps
    # are the models' outputs, which the actor loss does not train.
    obs = jax.random.normal(jax.random.key(3), (N, D))
    others_only = obs.at[0].set(0.0)

    def agent_0(actor, obs):
        return jnp.sum(jnp.sin(networks.policy(actor, obs, (), {})[0]))

    grads = jax.jit(jax.grad(agent_0))(actor, obs)
    for head in ("key", "value", "query"):
        assert float(jnp.abs(grads["agent"]["params"][head]["kernel"]).sum()) > 0, head
    heard = jax.jit(jax.grad(agent_0, argnums=1))(actor, others_only)
    assert float(jnp.abs(heard[1:]).sum()) > 0  # the others' observations reach agent 0 by their messages


def test_corrupted_messages_change_the_actions_and_no_noise_changes_nothing(networks, actor):
    obs = jax.random.normal(jax.random.key(7), (N, D))
    step = jax.jit(lambda obs, key, noise: networks.step(actor, obs, (), {}, key, noise)[0], static_argnums=2)
    clean = networks.policy(actor, obs, (), {})
    np.testing.assert_allclose(step(obs, jax.random.key(8), 0.0), clean, rtol=1e-5, atol=1e-6)
    assert float(jnp.abs(step(obs, jax.random.key(8), 1.0) - clean).max()) > 1e-3


@pytest.fixture(scope="module")
def trained():
    """A trainer after the warm-up, and one update round of it."""
    config = CONFIG.replace(total_steps=400, learning_starts=200, eval_every=200, buffer_size=1_000, batch_size=16)
    trainer = make_trainer(config.replace(n_envs=2, episode_length=10, eval_episodes=2, update_every=20))
    state = jax.jit(trainer.init)(jax.random.key(4))
    return trainer, state, jax.jit(trainer.update)(state)


def test_each_model_moves_on_its_own_loss_with_its_own_optimiser(trained):
    trainer, before, (after, metrics) = trained
    own, models = objectives.split_models(trainer.networks.auxiliary, before.actor)
    assert set(models) == {"action_model", "environment_model"} and set(own) == {"agent"}
    # The actor optimiser holds the agent's parameters only; each model has its own.
    assert jax.tree.structure(before.actor_opt[1][0].mu) == jax.tree.structure(own)
    assert set(before.auxiliary_opt) == set(models)
    for name in ("agent", *models):
        moved = jax.tree.map(lambda a, b: float(jnp.abs(a - b).max()), before.actor[name], after.actor[name])
        assert max(jax.tree.leaves(moved)) > 0, name
    for name in ("action_model_loss", "environment_model_loss"):
        assert np.isfinite(float(metrics[name])) and float(metrics[name]) > 0, name


def test_the_actor_loss_leaves_the_models_as_they_were(trained):
    trainer, state, _ = trained
    sample = jax.jit(trainer.buffer.sample)(state.buffer, jax.random.key(5)).experience
    update_actor = jax.jit(lambda state, sample: trainer.update_actor(state, trainer.replay(sample), jax.random.key(6)))
    after, _ = update_actor(state, sample)
    for name in ("action_model", "environment_model"):
        same = jax.tree.map(lambda a, b: bool(jnp.array_equal(a, b)), state.actor[name], after.actor[name])
        assert all(jax.tree.leaves(same)), name
    moved = jax.tree.map(lambda a, b: bool(jnp.array_equal(a, b)), state.actor["agent"], after.actor["agent"])
    assert not all(jax.tree.leaves(moved))


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"intention_size": 0}, "intention_size must be an integer >= 1"),
        ({"trajectory_key_size": 0}, "trajectory_key_size must be an integer >= 1"),
        ({"imagined_steps": 0}, "imagined_steps must be an integer >= 1"),
        ({"model_hidden": ()}, "model_hidden must be a non-empty tuple"),
        ({"model_learning_rate": 0.0}, "model_learning_rate must be a finite number > 0"),
    ],
)
def test_bad_settings_are_refused_with_what_is_allowed(changes, message):
    with pytest.raises(ValueError, match=message):
        make_trainer(CONFIG.replace(**changes))
