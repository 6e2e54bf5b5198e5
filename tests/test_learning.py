"""MADDPG and MD-MADDPG learn Cooperative Navigation with two agents within a CI budget, and a
learner with a broken critic target does not pass the same bar (chapter 4's communication
methods on the same schedule and bar: tests/test_learning_communication.py)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from marljax import losses
from marljax.config import TrainConfig
from marljax.train import make_trainer

pytestmark = pytest.mark.slow  # make test-slow

# 10,000 episodes of 100 steps, two seeds: about 12 s here.
CONFIG = TrainConfig(
    env="cn",
    n_agents=2,
    total_steps=1_001_000,
    learning_starts=1_000,
    eval_every=100_000,
    buffer_size=1_000_000,
    batch_size=256,
    actor_hidden=(64, 64),
    critic_hidden=(64, 64),
    eval_episodes=100,
)
N_EPISODES = 500


@pytest.fixture(scope="module")
def bar():
    """Above random by a clear margin, and within reach of the scripted policy: 65% of the
    way from the random policy's mean return to the scripted one's."""
    env = envs.make("cn", n_agents=2)
    scripted = envs.evaluate(env, jax.random.key(0), "scripted", N_EPISODES)["return"].mean()
    random = envs.evaluate(env, jax.random.key(0), "random", N_EPISODES)["return"].mean()
    return float(scripted - 0.35 * (scripted - random)), float(scripted), float(random)


def learned_return(config: TrainConfig) -> np.ndarray:
    trainer = make_trainer(config)
    keys = jax.vmap(jax.random.key)(jnp.arange(2))
    states, _ = jax.jit(jax.vmap(trainer.train))(keys)
    evaluate = jax.jit(jax.vmap(lambda state, key: trainer.evaluate(state.actor, key, N_EPISODES)))
    return np.asarray(evaluate(states, jax.vmap(jax.random.key)(jnp.arange(2) + 100))["return"]).mean(axis=1)


def test_maddpg_learns_cooperative_navigation(bar):
    threshold, scripted, random = bar
    returns = learned_return(CONFIG)
    assert (returns > threshold).all(), f"learned {returns}, bar {threshold:.1f} (scripted {scripted:.1f}, random {random:.1f})"


def test_md_maddpg_learns_cooperative_navigation(bar):
    """The memory-driven actors (small sizes, same schedule): about 100 s here."""
    threshold, scripted, random = bar
    config = CONFIG.replace(
        algo="md_maddpg",
        encoder_hidden=(64,),
        embedding_size=32,
        context_size=32,
        memory_size=32,
        action_hidden=(64,),
    )
    returns = learned_return(config)
    assert (returns > threshold).all(), f"learned {returns}, bar {threshold:.1f} (scripted {scripted:.1f}, random {random:.1f})"


def test_a_broken_critic_target_fails_the_bar(bar, monkeypatch):
    """The same run with the reward dropped from the TD target must not pass."""
    threshold, _, _ = bar
    correct = losses.td_target
    monkeypatch.setattr(losses, "td_target", lambda reward, *rest: correct(jnp.zeros_like(reward), *rest))
    returns = learned_return(CONFIG)
    assert (returns < threshold).all(), returns
