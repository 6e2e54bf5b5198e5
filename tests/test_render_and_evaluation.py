"""Episodes to GIF, and the episode metrics of `envs.evaluate`."""

import jax
import numpy as np
import pytest
from PIL import Image

import envs


@pytest.mark.parametrize("name", envs.names())
def test_any_episode_renders_to_a_gif(name, tmp_path):
    env = envs.make(name)
    states = envs.rollout(env, jax.random.key(0), "scripted")
    path = envs.save_gif(env, states, tmp_path / f"{name}.gif")
    with Image.open(path) as gif:
        assert gif.n_frames == len(states) > 1
        gif.seek(0)
        first = np.asarray(gif.convert("RGB"))
        gif.seek(gif.n_frames - 1)
        last = np.asarray(gif.convert("RGB"))
    assert (first != 255).any() and (first != last).any()  # something is drawn, and it moves


def test_frames_show_vision_radius_and_phase():
    po = envs.make("po_cn")
    states = envs.rollout(po, jax.random.key(1), "random")[:2]
    assert any(c.dashed for c in po.scene(states[0], po.default_params).circles)
    swap = envs.make("swapping_cn")
    scene = swap.scene(envs.rollout(swap, jax.random.key(1), "scripted")[-1], swap.default_params)
    assert "phase 2" in scene.caption


def test_terminated_episodes_end_early_and_are_masked():
    env = envs.make("sequential_cn")
    metrics = envs.evaluate(env, jax.random.key(2), "scripted", n_episodes=16)
    assert metrics["return"].shape == (16,)
    finished = metrics["length"] < env.default_params.max_steps
    assert finished.any()
    np.testing.assert_array_equal(metrics["phase"][finished], 2)  # they stopped because they were done
    assert (metrics["sync_occupation"] <= metrics["length"]).all()


def test_rollout_stops_at_the_end_of_the_episode():
    env = envs.make("cn", max_steps=7)
    assert len(envs.rollout(env, jax.random.key(3), "random")) == 8  # the reset state and 7 steps


def test_unknown_policy_name_is_refused():
    with pytest.raises(ValueError, match="policy must be 'scripted', 'random' or a function"):
        envs.evaluate(envs.make("cn"), jax.random.key(0), "greedy", 4)
