"""Episodes to GIF, and the episode metrics of `envs.evaluate`."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from PIL import Image

import envs
from envs.core.wrappers import unwrapped
from envs.evaluation import play
from envs.navigation.cooperative_navigation import AGENT_COLORS
from envs.render import CAPTION_HEIGHT
from tests.env_names import NAMES


def agent_pixels(frame: np.ndarray, color) -> int:
    return int(np.all(np.abs(frame.astype(int) - color) < 8, axis=-1).sum())


@pytest.mark.parametrize("name", NAMES)
def test_any_episode_renders_to_a_gif(name, tmp_path):
    env = envs.make(name, max_steps=50)  # 50 frames: Waterworld's 500-step episodes take 50 s to draw
    states = envs.record_episode(env, jax.random.key(0), "scripted")
    path = envs.save_gif(env, states, tmp_path / f"{name}.gif")
    with Image.open(path) as gif:
        assert gif.n_frames == len(states) > 1
        frames = []
        for index in (0, gif.n_frames - 1):
            gif.seek(index)
            frames.append(np.asarray(gif.convert("RGB")))
    # Every agent is drawn, in its own colour (the swarm tasks' leaders share one red). Line
    # Control's agents, of size 0.03, cover about 70 pixels.
    raw = unwrapped(env)
    colors = raw.agent_colors() if hasattr(raw, "agent_colors") else AGENT_COLORS[: env.n_agents]
    for frame in frames:
        for i, color in enumerate(colors):
            assert agent_pixels(frame, color) > 20, f"agent {i} not drawn"
    assert (frames[0][CAPTION_HEIGHT:] != frames[1][CAPTION_HEIGHT:]).any()  # the agents moved


def test_frames_show_vision_radius_and_swap_targets():
    po = envs.make("po_cn")
    state = envs.record_episode(po, jax.random.key(1), "random")[0]
    assert sum(c.dashed for c in po.scene(state, po.default_params).circles) == po.n_agents
    swap = envs.make("swapping_cn")
    states = envs.record_episode(swap, jax.random.key(1), "scripted")
    swapping = next(s for s in states if int(s.task.phase) == 1)
    scene = swap.scene(swapping, swap.default_params)
    assert "phase 1" in scene.caption and sum(c.dashed for c in scene.circles) == swap.n_agents
    assert "phase 2" in swap.scene(states[-1], swap.default_params).caption


def test_episode_metrics_reduce_only_the_running_steps():
    """evaluate() against a numpy reduction of the same episodes, some ended early."""
    env = envs.make("sequential_cn", terminate_on_completion=True)
    key = jax.random.key(2)
    metrics = envs.evaluate(env, key, "scripted", n_episodes=16)
    _, (_, running, reward, info, _) = jax.device_get(play(envs.VecEnv(unwrapped(env), 16), "scripted", key))
    length = running.sum(axis=0)
    assert (length < env.default_params.max_steps).any() and (length > 1).all()
    np.testing.assert_array_equal(metrics["length"], length)
    np.testing.assert_allclose(metrics["return"], np.where(running, reward, 0).sum(axis=0), rtol=1e-5)
    for name, metric in env.metrics.items():
        value = np.where(running, info[name].astype(float), np.nan)
        expected = {"sum": np.nansum, "mean": np.nanmean, "max": np.nanmax}[metric.reduction](value, axis=0)
        np.testing.assert_allclose(metrics[name], expected, rtol=1e-5, atol=1e-6, err_msg=name)
    np.testing.assert_array_equal(metrics["phase"][length < 100], 2)  # they ended because they were done


def test_evaluate_takes_per_environment_episode_lengths():
    env = envs.make("cn", auto_reset=False)
    params = env.default_params.replace(max_steps=jnp.array([5, 9, 5, 9]))
    metrics = envs.evaluate(env, jax.random.key(3), "random", n_episodes=4, params=params)
    np.testing.assert_array_equal(metrics["length"], [5, 9, 5, 9])


def test_record_episode_stops_at_the_end_of_the_episode():
    env = envs.make("cn", max_steps=7)
    assert len(envs.record_episode(env, jax.random.key(3), "random")) == 8  # the reset state and 7 steps


def test_unknown_policy_name_is_refused():
    with pytest.raises(ValueError, match="policy must be 'scripted', 'random', a function"):
        envs.evaluate(envs.make("cn"), jax.random.key(0), "greedy", 4)
