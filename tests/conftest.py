"""Shared small configs: compilation dominates small tests, so tests reuse these."""

import os

import pytest

from marljax.config import TrainConfig

# The default suite compiles far more than it runs, and LLVM's optimisation is most of XLA's
# CPU compile time: without it a trainer compiles about twice as fast (2.2x on 4 trainers,
# 2 cores, 2026-12-16). Results change only by float rounding (unoptimised code fuses no
# multiply-adds): tests/test_run.py still reproduces an earlier version's evaluation to 1e-6,
# and the float32 parity episodes of tests/test_swarm.py allow for it. `make test-slow` keeps
# the optimisation: its learning tests run a million steps, where run time dominates.
FAST_COMPILE = "--xla_backend_optimization_level=0"


def pytest_configure(config):
    """Before any test starts XLA (and inherited by the subprocesses tests start)."""
    if config.option.markexpr == "not slow" and "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + FAST_COMPILE).strip()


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
