"""When2Com: one step against a numpy hand computation for three agents, the threshold at
execution (and in training where asked), and inactive agents."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marljax.algorithms import when2com
from marljax.config import TrainConfig
from marljax.train import make_trainer

SETTINGS = when2com.When2ComSettings(match_size=4)
HIDDEN = (6, 5)


def dense(params: dict, x: np.ndarray) -> np.ndarray:
    return x @ np.asarray(params["kernel"]) + (np.asarray(params["bias"]) if "bias" in params else 0.0)


def numpy_step(params: dict, obs: np.ndarray, threshold: float | None, own: bool = True):
    p = params["params"]
    n = obs.shape[0]
    values = [np.maximum(dense(p["value"], o), 0.0) for o in obs]
    trunks = [np.maximum(dense(p["match_trunk"], o), 0.0) for o in obs]
    keys = [dense(p["key"], t) for t in trunks]
    logits, weights = [], np.zeros((n, n))
    for i in range(n):
        w_q = dense(p["general"], dense(p["query"], trunks[i]))
        scores = np.array([keys[j] @ w_q for j in range(n)])
        alpha = np.exp(scores - scores.max()) / np.exp(scores - scores.max()).sum()
        if threshold is not None:
            alpha = np.where(alpha > threshold, alpha, 0.0)
        weights[i] = alpha
        z = sum(alpha[j] * values[j] for j in range(n))
        z = np.concatenate([values[i], z]) if own else z
        logits.append(dense(p["pi"]["Dense_1"], np.maximum(dense(p["pi"]["Dense_0"], z), 0.0)))
    return np.array(logits), weights


@pytest.mark.parametrize(("threshold", "own"), [(None, True), (0.3, True), (0.3, False)])
def test_one_step_equals_a_hand_computation_for_three_agents(threshold, own):
    actor = when2com.When2ComActor(HIDDEN, when2com.When2ComSettings(match_size=4, own_encoding=own), 5)
    obs = 2.0 * jax.random.normal(jax.random.key(0), (3, 7))
    params = jax.jit(actor.init)(jax.random.key(1), obs)
    logits, weights = jax.jit(actor.apply, static_argnums=3)(params, obs, None, threshold)
    expected_logits, expected_weights = numpy_step(params, np.asarray(obs), threshold, own)
    np.testing.assert_allclose(weights, expected_weights, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(logits, expected_logits, rtol=1e-5, atol=1e-5)


def test_execution_keeps_exactly_the_weights_above_the_threshold():
    weights = jax.nn.softmax(3.0 * jax.random.normal(jax.random.key(2), (64, 4, 4)), axis=-1)
    kept = when2com.thresholded(weights, 0.2)
    above = np.asarray(weights) > 0.2
    np.testing.assert_array_equal(np.asarray(kept)[above], np.asarray(weights)[above])  # not renormalised
    np.testing.assert_array_equal(np.asarray(kept)[~above], 0.0)
    assert 0 < above.sum() < above.size
    rate = float(when2com.communication_rate(kept))
    off_diagonal = above & ~np.eye(4, dtype=bool)
    assert rate == pytest.approx(off_diagonal.sum(-1).mean())


@pytest.mark.parametrize("in_training", [False, True])
def test_the_learner_acts_soft_or_thresholded_and_executes_thresholded(in_training):
    config = TrainConfig(env="formation_control", algo="when2com", n_agents=3).replace(
        actor_hidden=HIDDEN, critic_hidden=(8,), match_size=4, threshold=0.3, threshold_in_training=in_training
    )
    networks = make_trainer(config).networks
    obs = 2.0 * jax.random.normal(jax.random.key(3), (3, 6))
    actor, _ = networks.init(jax.random.key(4), obs)
    soft = numpy_step(actor, np.asarray(obs), None)[0]
    hard = numpy_step(actor, np.asarray(obs), 0.3)[0]
    assert not np.allclose(soft, hard)
    acting, _, _ = networks.step(actor, obs, (), {})
    executing, _, _ = networks.execution_step(actor, obs, (), {})
    np.testing.assert_allclose(acting, hard if in_training else soft, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(executing, hard, rtol=1e-5, atol=1e-5)
    _, _, sent = networks.messages(actor, obs, (), {})
    np.testing.assert_allclose(sent["weights"], numpy_step(actor, np.asarray(obs), 0.3)[1], rtol=1e-5, atol=1e-6)


def test_inactive_agents_get_no_weight():
    actor = when2com.When2ComActor(HIDDEN, SETTINGS, 5)
    obs = jax.random.normal(jax.random.key(5), (3, 7))
    params = jax.jit(actor.init)(jax.random.key(6), obs)
    _, weights = actor.apply(params, obs, jnp.array([True, True, False]))
    np.testing.assert_array_equal(np.asarray(weights)[:, 2], 0.0)
    np.testing.assert_allclose(np.asarray(weights).sum(-1), 1.0, rtol=1e-6)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"match_size": 0}, "match_size must be an integer >= 1"),
        ({"threshold": 1.0}, "threshold must be in \\[0, 1\\)"),
        ({"actor_hidden": ()}, "actor_hidden must be a non-empty tuple"),
    ],
)
def test_bad_settings_are_refused_with_what_is_allowed(changes, message):
    config = TrainConfig(env="formation_control", algo="when2com", n_agents=3).replace(**changes)
    with pytest.raises(ValueError, match=message):
        make_trainer(config)
