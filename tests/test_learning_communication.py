"""Chapter 4's communication methods learn Cooperative Navigation with two agents, on
tests/test_learning.py's schedule and bar (a file of their own, so that pytest-xdist runs
these beside the chapter 3 ones); ST-MARL on a fifth of that schedule, against a lower bar."""

import pytest

from tests.test_learning import CONFIG, bar, learned_return  # noqa: F401 (bar: the fixture)

pytestmark = pytest.mark.slow  # make test-slow


@pytest.mark.parametrize(
    "algo",
    [
        "tarmac",  # delayed key-query messages
        "when2com",  # encodings weighted by attention, thresholded at execution
        "intention_sharing",  # messages from a step imagined with learned models
    ],
)
def test_a_communication_method_learns_cooperative_navigation(bar, algo):  # noqa: F811
    threshold, scripted, random = bar
    returns = learned_return(CONFIG.replace(algo=algo))
    assert (returns > threshold).all(), f"learned {returns}, bar {threshold:.1f} (scripted {scripted:.1f}, random {random:.1f})"


def test_st_marl_learns_cooperative_navigation(bar):  # noqa: F811
    """Its sequence replay recomputes 5 steps per sample, so a fifth of the schedule (2,000
    episodes; about 90 s here), and the bar halfway from random to scripted (above random by
    a clear margin; MADDPG's and ST-MARL's returns after 2,000 episodes are -44 to -48,
    against random's -109 and a bar of -60)."""
    _, scripted, random = bar
    threshold = (scripted + random) / 2
    returns = learned_return(CONFIG.replace(algo="st_marl", total_steps=201_000, eval_every=20_000))
    assert (returns > threshold).all(), f"learned {returns}, bar {threshold:.1f} (scripted {scripted:.1f}, random {random:.1f})"
