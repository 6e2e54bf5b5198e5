"""Our Waterworld against PettingZoo 1.25.0's waterworld_v4 (the `reference` extra, which
the lock installs; skipped without it), on the statistics of
experiments/chapter3/waterworld_reference.py: under random actions the two agree on what
decides the task's difficulty (thrust, poison, encounters, the rarity of captures); the
reference's return counts the last pursuer's thrust twice; with our scripted policy the
reference's capture rule (respawn only on separation, a contact counter that goes negative)
captures far less food than ours. envs/README.md says what follows from each."""

import numpy as np
import pytest

pytest.importorskip("pettingzoo.sisl.waterworld_v4", reason="the reference extra (pettingzoo 1.25.0, pymunk < 7)")

from experiments.chapter3 import waterworld_reference as reference  # noqa: E402

STEPS = reference.SETTING["max_cycles"]


@pytest.fixture(scope="module")
def random_play():
    return reference.our_statistics("random", 16), reference.reference_statistics("random", 6)


def test_random_play_costs_the_same_thrust_and_meets_the_same_poison_and_food(random_play):
    ours, theirs = random_play
    assert ours["thrust"].mean() == pytest.approx(theirs["thrust"].mean(), abs=0.003)  # 0.184 a pursuer-step
    # Seeded, so deterministic; the margins are about three standard errors of the means (20 episodes each:
    # poison 10.05 +- 3.35 and 9.80 +- 3.11, encounters 35.9 +- 13.6 and 33.9 +- 18.8, return -186.5 +- 6.8
    # and -188.3 +- 2.8 with the thrust paid once).
    assert abs(ours["poison"].mean() - theirs["poison"].mean()) < 5
    assert abs(ours["encounters"].mean() - theirs["encounters"].mean()) < 25
    assert abs(ours["return"].mean() - theirs["return_thrust_once"].mean()) < 10
    assert ours["food"].mean() < 1 and theirs["food"].mean() < 1  # random pursuers almost never capture


def test_the_reference_return_pays_the_last_pursuer_s_thrust_twice(random_play):
    _, theirs = random_play
    extra = theirs["return"] - theirs["return_thrust_once"]  # per episode, the mean over 2 pursuers
    # The second pursuer's thrust once more, halved by the mean over pursuers.
    np.testing.assert_allclose(extra, -0.5 * theirs["thrust"] * STEPS, rtol=0.05)


def test_the_reference_capture_rule_holds_food_that_our_rule_releases():
    ours, theirs = reference.our_statistics("scripted", 4), reference.reference_statistics("scripted", 2)
    assert ours["food"].mean() > 30  # 42.0 +- 3.6 over 20 episodes
    assert theirs["food"].mean() < ours["food"].mean() / 4  # 3.4 +- 1.0: the pair holds the food, no respawn
    assert theirs["encounters"].mean() > 5 * ours["encounters"].mean()  # touching it nearly every step
