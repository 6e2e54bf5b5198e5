"""Shared small configs: compilation dominates small tests, so tests reuse these."""

import os

import pytest

# Tests compile far more than they run, and LLVM's optimisation is most of XLA's CPU compile
# time: without it a trainer compiles about twice as fast (2.2x on 4 trainers, 2 cores,
# 2026-12-16). Results change only by float rounding (unoptimised code fuses no
# multiply-adds): tests/test_run.py still reproduces an earlier version's evaluation to 1e-6,
# and the float32 parity episodes of tests/test_swarm.py allow for it. Set here, before jax
# is imported, so that the subprocesses the tests start inherit it.
if "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_backend_optimization_level=0").strip()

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
