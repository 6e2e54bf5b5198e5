"""Episodes to GIF: roll out one environment, draw each state's `Scene`, save the frames.

    states = envs.record_episode(env, key, policy="scripted")
    envs.save_gif(env, states, "cn.gif")
"""

from __future__ import annotations

import operator
from pathlib import Path
from typing import Any

import jax
from PIL import Image, ImageDraw

from envs.core.environment import Environment, host_state
from envs.core.wrappers import VecEnv, unwrapped
from envs.evaluation import Policy, episode_steps, play

SIZE = 400
CAPTION_HEIGHT = 22


def record_episode(env: Environment, key: jax.Array, policy: str | Policy = "scripted", params: Any = None) -> list:
    """The states of one episode of one environment, first to last (host arrays).

    `policy` is as in `envs.evaluate`: "scripted", "random", or a function
    `(key, obs [1, N, obs_dim], state) -> actions [1, ...]` (a batch of one)."""
    venv = VecEnv(unwrapped(env), 1)
    n_steps = episode_steps(venv.resolve(params))
    first, (states, running, _, _) = jax.device_get(jax.jit(lambda key: play(venv, policy, key, params, n_steps))(key))
    states = host_state(states, 0)
    return [host_state(first, 0)] + [jax.tree.map(operator.itemgetter(t), states) for t in range(int(running[:, 0].sum()))]


def render_frames(env: Environment, states: list, params: Any = None) -> list[Image.Image]:
    """One image per state, all with the same camera."""
    env = unwrapped(env)
    params = env.resolve(params)
    scenes = [env.scene(state, params) for state in states]
    extent = 1.05 * max([1.2] + [max(abs(c.x), abs(c.y)) + c.radius for scene in scenes for c in scene.circles])
    scale = SIZE / (2 * extent)

    def pixel(x, y):
        return (x + extent) * scale, CAPTION_HEIGHT + (extent - y) * scale

    frames = []
    for scene in scenes:
        image = Image.new("RGB", (SIZE, SIZE + CAPTION_HEIGHT), (255, 255, 255))
        draw = ImageDraw.Draw(image)
        draw.rectangle((*pixel(-1.0, 1.0), *pixel(1.0, -1.0)), outline=(220, 220, 220))  # the spawn square
        for c in scene.circles:
            (x0, y0), (x1, y1) = pixel(c.x - c.radius, c.y + c.radius), pixel(c.x + c.radius, c.y - c.radius)
            if c.dashed:
                for start in range(0, 360, 15):
                    draw.arc((x0, y0, x1, y1), start, start + 8, fill=c.color)
            else:
                draw.ellipse((x0, y0, x1, y1), fill=c.color, outline=(0, 0, 0))
        draw.text((6, 5), f"{env.name}   {scene.caption}", fill=(0, 0, 0))
        frames.append(image)
    return frames


def save_gif(env: Environment, states: list, path: str | Path, params: Any = None, fps: int = 10) -> Path:
    """Writes the episode as an animated GIF and returns its path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames = render_frames(env, states, params)
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=int(1000 / fps), loop=0)
    return path
