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

from envs.core.environment import Environment, Scene, host_state
from envs.core.wrappers import VecEnv, unwrapped
from envs.evaluation import AnyPolicy, episode_steps, play

SIZE = 400
CAPTION_HEIGHT = 22
GAUGE_HEIGHT = 30  # the strip of a scene's arrow and bars, when it has them
#: Outline colours: of the spawn square, of an arena's walls.
SPAWN_SQUARE, WALLS = (220, 220, 220), (90, 90, 90)
OUTLINES = (SPAWN_SQUARE, WALLS)


def record_episode(env: Environment, key: jax.Array, policy: AnyPolicy = "scripted", params: Any = None) -> list:
    """The states of one episode of one environment, first to last (host arrays).

    `policy` is as in `envs.evaluate`: "scripted", "random", or a function
    `(key, obs [1, N, obs_dim], state) -> actions [1, ...]` (a batch of one)."""
    venv = VecEnv(unwrapped(env), 1)
    n_steps = episode_steps(venv.resolve(params))
    first, (states, running, _, _, _) = jax.device_get(jax.jit(lambda key: play(venv, policy, key, params, n_steps))(key))
    states = host_state(states, 0)
    return [host_state(first, 0)] + [jax.tree.map(operator.itemgetter(t), states) for t in range(int(running[:, 0].sum()))]


def scenes_of(env: Environment, states: list, params: Any = None) -> list[Scene]:
    """What each state's frame shows."""
    env = unwrapped(env)
    params = env.resolve(params)
    return [env.scene(state, params) for state in states]


def render_frames(env: Environment, states: list, params: Any = None) -> list[Image.Image]:
    """One image per state, all with the same camera."""
    return draw_scenes(unwrapped(env).name, scenes_of(env, states, params))


def draw_scenes(name: str, scenes: list[Scene]) -> list[Image.Image]:
    """One RGB image per scene, all with the same camera; `name` heads each caption."""
    if scenes and all(scene.walled for scene in scenes):  # a walled arena: frame it, with a small margin
        x0, y0, x1, y1 = scenes[0].square
        margin = 0.03 * max(x1 - x0, y1 - y0)
        left, top, width = x0 - margin, y1 + margin, max(x1 - x0, y1 - y0) + 2 * margin
    else:  # centred on the origin, wide enough for every circle
        extent = 1.05 * max([1.2] + [max(abs(c.x), abs(c.y)) + c.radius for scene in scenes for c in scene.circles])
        left, top, width = -extent, extent, 2 * extent
    scale = SIZE / width

    def pixel(x, y):
        return (x - left) * scale, CAPTION_HEIGHT + (top - y) * scale

    frames = []
    for scene in scenes:
        gauges = scene.arrow is not None or bool(scene.bars)
        image = Image.new("RGB", (SIZE, SIZE + CAPTION_HEIGHT + GAUGE_HEIGHT * gauges), (255, 255, 255))
        draw = ImageDraw.Draw(image)
        if gauges:
            draw_gauges(draw, scene, SIZE + CAPTION_HEIGHT)
        x0, y0, x1, y1 = scene.square  # the spawn square (light), or the walls (dark)
        draw.rectangle((*pixel(x0, y1), *pixel(x1, y0)), outline=WALLS if scene.walled else SPAWN_SQUARE)
        for c in scene.circles:
            (x0, y0), (x1, y1) = pixel(c.x - c.radius, c.y + c.radius), pixel(c.x + c.radius, c.y - c.radius)
            if c.dashed:
                for start in range(0, 360, 15):
                    draw.arc((x0, y0, x1, y1), start, start + 8, fill=c.color)
            else:
                draw.ellipse((x0, y0, x1, y1), fill=c.color, outline=(0, 0, 0))
        draw.text((6, 5), f"{name}   {scene.caption}", fill=(0, 0, 0))
        frames.append(image)
    return frames


def draw_gauges(draw: ImageDraw.ImageDraw, scene: Scene, top: int) -> None:
    """The strip under the picture: the arrow at its left (its full length, 1, is the
    strip's height), then one bar per entry, filled to its fraction."""
    middle, half = top + GAUGE_HEIGHT / 2, GAUGE_HEIGHT / 2 - 3
    draw.line((0, top, SIZE, top), fill=SPAWN_SQUARE)
    if scene.arrow is not None:
        x, y = scene.arrow
        cx, tip = half + 6, (half + 6 + x * half, middle - y * half)
        draw.ellipse((cx - half, middle - half, cx + half, middle + half), outline=SPAWN_SQUARE)
        draw.line((cx, middle, *tip), fill=(0, 0, 0), width=2)
        draw.ellipse((tip[0] - 2, tip[1] - 2, tip[0] + 2, tip[1] + 2), fill=(0, 0, 0))
    if scene.bars:
        left = 2 * half + 20
        width = (SIZE - left - 6) / len(scene.bars)
        for k, (fraction, color) in enumerate(scene.bars):
            x0, x1 = left + k * width + 2, left + (k + 1) * width - 2
            draw.rectangle((x0, middle - 6, x1, middle + 6), outline=(0, 0, 0))
            if fraction > 0:
                draw.rectangle((x0, middle - 6, x0 + (x1 - x0) * min(fraction, 1.0), middle + 6), fill=color)


def gif_palette(scenes: list[Scene]) -> Image.Image | None:
    """A palette image holding every colour the frames draw, exactly: white, black, the greys
    of the outlines and the caption (every eighth grey level), and each circle's colour. Mapping
    a frame onto it is a nearest-colour lookup, several times faster than the median cut of
    an adaptive palette, which is what a long episode (Waterworld's 1000 frames) needs. None
    when the scenes use too many colours for one palette."""
    colors = {(255, 255, 255), (0, 0, 0), *OUTLINES, *((g, g, g) for g in range(0, 256, 8))}
    colors |= {tuple(c.color) for scene in scenes for c in scene.circles}
    if len(colors) > 256:
        return None
    flat = [value for color in sorted(colors) for value in color]
    palette = Image.new("P", (1, 1))
    palette.putpalette(flat + flat[:3] * (256 - len(colors)))
    return palette


def save_gif(env: Environment, states: list, path: str | Path, params: Any = None, fps: int = 10) -> Path:
    """Writes the episode as an animated GIF and returns its path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    scenes = scenes_of(env, states, params)
    frames = draw_scenes(unwrapped(env).name, scenes)
    palette = gif_palette(scenes)
    if palette is not None:  # else Pillow's adaptive palette, frame by frame
        frames = [frame.quantize(palette=palette, dither=Image.Dither.NONE) for frame in frames]
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=int(1000 / fps), loop=0)
    return path
