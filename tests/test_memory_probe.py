"""The memory probe (experiments/chapter3/memory_probe.py) on committed MD-MADDPG actors:
interventions that cannot change anything change nothing, ones that can do, and the
decoder scores what it should."""

import json

import jax
import numpy as np
import pytest

from experiments import cells
from experiments.chapter3 import __main__ as chapter3
from experiments.chapter3 import memory_probe
from marljax.train import make_trainer

OUT = chapter3.ROOT / "reduced"


def trained(name):
    record = json.loads((OUT / "cells" / f"{name}.json").read_text())
    config, actors = cells.load_actors(OUT, record)
    return make_trainer(config), jax.tree.map(lambda x: x[0], actors)


@pytest.fixture(scope="module")
def sync_cn():
    return trained("sync_cn-2-md_maddpg")


def test_a_device_swapped_with_itself_or_never_written_changes_nothing(sync_cn):
    trainer, actor = sync_cn
    key = jax.random.key(3)
    alone = {i: memory_probe.play_intervened(trainer, actor, key, 1, i) for i in ("none", "swapped")}
    np.testing.assert_array_equal(alone["none"]["return"], alone["swapped"]["return"])  # one episode: rolled onto itself
    mute, mute_actor = trained("cn-2-md_maddpg-no_write")  # its device stays at zeros: reset is the same play
    plays = [memory_probe.play_intervened(mute, mute_actor, key, 4, i)["return"] for i in ("none", "reset")]
    np.testing.assert_allclose(plays[0], plays[1], rtol=1e-6)


def test_swapping_and_resetting_a_written_device_change_what_the_agents_read(sync_cn):
    trainer, actor = sync_cn
    played = {i: memory_probe.play_intervened(trainer, actor, jax.random.key(4), 8, i) for i in memory_probe.INTERVENTIONS}
    for intervention in ("swapped", "reset"):
        assert not np.allclose(played[intervention]["read"], played["none"]["read"])
    assert played["none"]["obs"].shape[:3] == played["none"]["read"].shape[:3] == (8, 100, 2)
    with pytest.raises(ValueError, match="unknown intervention 'frozen'; allowed: none, swapped, reset"):
        memory_probe.play_intervened(trainer, actor, jax.random.key(0), 2, "frozen")


def test_the_decoder_scores_a_linear_target_and_noise():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, 5))
    y = x[:, :2] @ np.array([[1.0, -2.0], [0.5, 3.0]])
    assert memory_probe.ridge_r2(x[:200], y[:200], x[200:], y[200:]) > 0.99
    noise = rng.normal(size=(400, 2))
    assert abs(memory_probe.ridge_r2(x[:200], noise[:200], x[200:], noise[200:])) < 0.1
