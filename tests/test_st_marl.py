"""ST-MARL: a rollout of three steps against a numpy hand computation for three agents (in
both orders of its graph and recurrent parts), the carried state step by step, and its
settings."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from marljax.algorithms import st_marl
from marljax.config import TrainConfig
from marljax.train import make_trainer

HIDDEN = (8,)
HEADS = 2
TINY = (
    TrainConfig(env="formation_control", algo="st_marl", n_agents=3)
    .replace(actor_hidden=HIDDEN, critic_hidden=(8,), graph_heads=HEADS, n_envs=2, batch_size=16, buffer_size=1_000)
    .replace(update_every=20, learning_starts=40, total_steps=80, eval_every=40, eval_episodes=2)
)


def dense(params: dict, x: np.ndarray) -> np.ndarray:
    return x @ np.asarray(params["kernel"]) + (np.asarray(params["bias"]) if "bias" in params else 0.0)


def sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


def numpy_lstm(p: dict, carry, x):
    c, h = carry
    gate = {g: dense(p["i" + g], x) + dense(p["h" + g], h) for g in "ifgo"}
    c = sigmoid(gate["f"]) * c + sigmoid(gate["i"]) * np.tanh(gate["g"])
    return c, sigmoid(gate["o"]) * np.tanh(c)


def numpy_attention(p: dict, x: np.ndarray) -> np.ndarray:
    n, width = x.shape
    d = width // HEADS
    q, k, v = (dense(p[name], x).reshape(n, HEADS, d) for name in ("query", "key", "value"))
    out = np.zeros((n, HEADS, d))
    for i in range(n):
        for head in range(HEADS):
            scores = np.array([q[i, head] @ k[j, head] / np.sqrt(d) for j in range(n)])
            w = np.exp(scores - scores.max()) / np.exp(scores - scores.max()).sum()
            out[i, head] = sum(w[j] * v[j, head] for j in range(n))
    return out.reshape(n, width)


def numpy_step(params: dict, obs: np.ndarray, carry, order: str):
    p = params["params"]
    x = np.maximum(dense(p["Dense_0"], obs), 0.0)
    if order == "graph_then_lstm":
        carry = numpy_lstm(p["lstm"], carry, np.concatenate([x, numpy_attention(p["graph"], x)], -1))
        features = carry[1]
    else:
        carry = numpy_lstm(p["lstm"], carry, x)
        features = np.concatenate([carry[1], numpy_attention(p["graph"], carry[1])], -1)
    return dense(p["pi"], features), carry


@pytest.mark.parametrize("order", st_marl.ORDERS)
def test_a_rollout_equals_a_hand_computation_step_by_step(order):
    config = TrainConfig(env="formation_control", algo="st_marl", n_agents=3).replace(
        actor_hidden=HIDDEN, critic_hidden=(8,), graph_heads=HEADS, order=order
    )
    networks = make_trainer(config).networks
    obs = jax.random.normal(jax.random.key(0), (3, 3, 6))  # [T, N, D]
    actor, _ = jax.jit(networks.init)(jax.random.key(1), obs[0])
    step = jax.jit(lambda actor, obs, carry: networks.step(actor, obs, carry, {}))
    carry = networks.init_carry(3, {})
    expected = tuple(np.zeros((3, HIDDEN[-1])) for _ in range(2))
    for t in range(3):
        out, _, carry = step(actor, obs[t], carry)
        logits, expected = numpy_step(actor, np.asarray(obs[t]), expected, order)
        np.testing.assert_allclose(out, logits, rtol=1e-4, atol=1e-5)
        for ours, theirs in zip(carry, expected):
            np.testing.assert_allclose(ours, theirs, rtol=1e-4, atol=1e-5)


def test_it_replays_sequences_of_the_burn_in_and_one_step():
    config = TrainConfig(env="formation_control", algo="st_marl", n_agents=3).replace(actor_hidden=HIDDEN, burn_in=3)
    assert make_trainer(config).learner.sequence_length == 4


def test_a_burn_in_of_0_trains_its_step_from_the_stored_carry():
    config = TINY.replace(burn_in=0)
    trainer = make_trainer(config)
    assert trainer.learner.sequence_length == 1 and trainer.learner.replays_sequences
    state = jax.jit(trainer.init)(jax.random.key(0))
    replay = trainer.replay(jax.jit(trainer.buffer.sample)(state.buffer, jax.random.key(1)).experience)
    last = replay.batch
    act = jax.vmap(trainer.networks.step, in_axes=(None, 0, 0, 0))
    expected, _, _ = jax.jit(act)(state.actor, last.obs, last.carry, last.masks)
    np.testing.assert_allclose(jax.jit(replay.outputs)(state.actor), expected, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"order": "both"}, "order must be 'graph_then_lstm' or 'lstm_then_graph'"),
        ({"graph_heads": 3}, "graph_heads must be an integer >= 1 that divides the last actor_hidden width 8"),
        ({"burn_in": -1}, "burn_in must be an integer >= 0"),
        (  # 10 environments: 100 warm-up steps each (learning_starts 1,000), 200 buffered
            {
                "burn_in": 100,
                "learning_starts": 1_000,
                "buffer_size": 2_000,
                "total_steps": 3_000,
                "eval_every": 1_000,
                "batch_size": 64,
            },
            "sequences of 101 steps .* buffer \\(buffer_size / n_envs = 200 steps\\) .*"
            " warm-up \\(learning_starts / n_envs = 100",
        ),
    ],
)
def test_bad_settings_are_refused_with_what_is_allowed(changes, message):
    config = TrainConfig(env="formation_control", algo="st_marl", n_agents=3).replace(actor_hidden=HIDDEN, **changes)
    with pytest.raises(ValueError, match=message):
        make_trainer(config)
