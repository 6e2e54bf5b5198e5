"""Chapter 4's communication methods learn Cooperative Navigation with two agents, on
tests/test_learning.py's schedule and bar (a file of their own, so that pytest-xdist runs
these beside the chapter 3 ones). ST-MARL is not here yet: on this schedule its sequence
replay (5 steps recomputed per sample) ran over an hour on 2 cores without finishing."""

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
