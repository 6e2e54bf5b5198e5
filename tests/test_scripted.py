"""Each task's scripted reference policy scores clearly above a random policy."""

import jax
import numpy as np
import pytest

import envs
from tests.env_names import SAME_CODE_AS_ANOTHER

N_EPISODES = 64


# Cooperative Navigation's variants take continuous actions as cn does: those cases run in
# make test-slow.
CN_VARIANTS = ("po_cn", "sync_cn", "sequential_cn", "swapping_cn")
CASES = [
    pytest.param(name, continuous, id=f"{name}-{'continuous' if continuous else 'discrete'}", marks=marks)
    for name in envs.names()
    for continuous, marks in (
        (False, pytest.mark.slow if name in SAME_CODE_AS_ANOTHER else ()),
        (True, pytest.mark.slow if name in CN_VARIANTS + SAME_CODE_AS_ANOTHER else ()),
    )
]


@pytest.mark.parametrize(("name", "continuous"), CASES)
def test_scripted_policy_beats_random(name, continuous):
    kind = "continuous" if continuous else "discrete"
    if kind not in envs.make(name).action_kinds:
        pytest.skip(f"{name} has no {kind} actions")
    env = envs.make(name, continuous=continuous)
    key = jax.random.key(0)
    scripted = envs.evaluate(env, key, "scripted", N_EPISODES)["return"]
    random = envs.evaluate(env, key, "random", N_EPISODES)["return"]
    gap = scripted.mean() - random.mean()
    standard_error = np.sqrt(scripted.var() / N_EPISODES + random.var() / N_EPISODES)
    assert gap > 10 * standard_error, (scripted.mean(), random.mean(), standard_error)
    assert gap > 0.5 * abs(random.mean()), (scripted.mean(), random.mean())


def test_scripted_policies_solve_the_coordination_tasks():
    """Beyond the return: the phase-based tasks are actually completed."""
    key = jax.random.key(1)
    sync = envs.evaluate(envs.make("sync_cn"), key, "scripted", N_EPISODES)
    assert sync["sync_occupation"].mean() > 50 and sync["not_sync_occupation"].mean() < 5
    # Ending the episodes on completion shows how long the tasks took.
    sequential = envs.evaluate(envs.make("sequential_cn", terminate_on_completion=True), key, "scripted", N_EPISODES)
    assert (sequential["phase"] == 2).mean() > 0.9 and sequential["length"].mean() < 40
    swapping = envs.evaluate(envs.make("swapping_cn", terminate_on_completion=True), key, "scripted", N_EPISODES)
    assert (swapping["phase"] == 2).mean() > 0.9 and swapping["length"].mean() < 60
