"""Shared small configs: compilation dominates small tests, so tests reuse these."""

import pytest

from marljax.config import TrainConfig

#: Two evaluation periods of a tiny MADDPG on 2-agent Cooperative Navigation.
TINY = TrainConfig(
    env="cn",
    n_agents=2,
    total_steps=5_000,
    learning_starts=1_000,
    eval_every=2_000,
    buffer_size=5_000,
    batch_size=128,
    actor_hidden=(16,),
    critic_hidden=(16,),
    eval_episodes=8,
    final_eval_episodes=16,
)


@pytest.fixture(scope="session")
def tiny():
    return TINY
