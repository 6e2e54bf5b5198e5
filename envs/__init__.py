"""Pure-JAX multi-agent environments of the thesis: the particle world and its tasks.

    import envs
    env = envs.make("cn", n_agents=3)
    obs, state = env.reset(key)
    obs, state, reward, done, info = env.step(key, state, actions)

See envs/README.md for the API, the layout and every decision taken where the
thesis is silent.
"""

from envs.core.environment import Environment, Metric, Scene, host_state
from envs.core.particles import PhysicsParams
from envs.core.wrappers import AutoReset, VecEnv
from envs.evaluation import RecurrentPolicy, episode_metrics, evaluate
from envs.registry import make, names
from envs.render import record_episode, render_frames, save_gif

__all__ = [
    "AutoReset",
    "Environment",
    "Metric",
    "PhysicsParams",
    "RecurrentPolicy",
    "Scene",
    "VecEnv",
    "episode_metrics",
    "evaluate",
    "host_state",
    "make",
    "names",
    "render_frames",
    "record_episode",
    "save_gif",
]
