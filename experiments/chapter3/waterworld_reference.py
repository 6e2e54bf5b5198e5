"""Our Waterworld beside its reference, PettingZoo 1.25.0's `sisl/waterworld_v4` (pymunk),
on the same statistics, with the same policies (issue: "Waterworld against its reference"):

    python -m experiments.chapter3.waterworld_reference --episodes 10

Both run the thesis's setting (2 pursuers, n_coop 2, 1000-step episodes) with the
reference's other defaults, which are ours. Per episode: the return (the mean over pursuers
of each one's summed reward), food captures, poison touches, encounter steps (a pursuer
touching food: the observation's flag), the thrust penalty per pursuer-step, and how often
a pursuer senses some food (a food ray below 1). The policies are uniformly random actions
and our scripted one (envs/waterworld/scripted.py), which plays the reference from its
bodies' positions and velocities read into our state.

The reference's return is its AEC environment's, summed over each cycle of agent steps as
its parallel API does: that counts the last pursuer's thrust penalty twice (its
`control_rewards` are added at its own step, then again inside `last_rewards`), so the
table also gives it with every thrust paid once (`return, thrust once`). Needs the
`reference` extra (pettingzoo 1.25.0, pymunk < 7), which the lock installs.
"""

from __future__ import annotations

import argparse
import contextlib
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import envs
from envs.core.wrappers import VecEnv, unwrapped
from marljax.report import machine

SETTING = {"n_pursuers": 2, "n_coop": 2, "max_cycles": 1000}
STATISTICS = {
    "return": "return (mean over pursuers)",
    "return_thrust_once": "return, thrust once",
    "food": "food captures",
    "poison": "poison touches",
    "encounters": "encounter steps per pursuer",
    "thrust": "thrust penalty per pursuer-step",
    "food_sensed": "pursuer-steps sensing food",
}
OUT = Path(__file__).resolve().parents[2] / "experiments" / "results" / "chapter3" / "waterworld_reference.md"


def ours_env():
    return envs.make("waterworld", n_agents=SETTING["n_pursuers"])


def our_statistics(policy: str, n_episodes: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Per-episode statistics of our Waterworld, every episode in one batch."""
    env = ours_env()
    venv = VecEnv(env, n_episodes)
    params = unwrapped(env).resolve(None)
    k = unwrapped(env).n_sensors

    def act(key, obs, state):
        if policy == "scripted":
            return venv.scripted_actions(state, params)
        return jax.random.uniform(key, (n_episodes, env.n_agents, 2), minval=-1.0, maxval=1.0)

    @jax.jit
    def run(key):
        obs, state = venv.reset(key, params)

        def body(carry, key):
            obs, state = carry
            key_act, key_step = jax.random.split(key)
            actions = act(key_act, obs, state)
            obs, state, reward, _, info = venv.step(key_step, state, actions, params)
            thrust = 0.5 * jnp.minimum(jnp.linalg.norm(0.5 * actions, axis=-1), 0.5)  # [B, N]
            sensed = jnp.any(obs[..., 2 * k : 3 * k] < 1.0, axis=-1)
            return (obs, state), (
                reward.mean(1),
                info["food"],
                info["poison"],
                obs[..., 8 * k].mean(1),
                thrust.mean(1),
                sensed.mean(1),
            )

        _, out = jax.lax.scan(body, (obs, state), jax.random.split(key, SETTING["max_cycles"]))
        return out

    reward, food, poison, encounters, thrust, sensed = (np.asarray(x) for x in run(jax.random.PRNGKey(seed)))
    steps = SETTING["max_cycles"]
    return {
        "return": reward.sum(0),
        "return_thrust_once": reward.sum(0),
        "food": food.sum(0),
        "poison": poison.sum(0),
        "encounters": encounters.sum(0),
        "thrust": thrust.sum(0) / steps,
        "food_sensed": sensed.sum(0) / steps,
    }


@contextlib.contextmanager
def counting_reference():
    """PettingZoo's Waterworld class with its contact callbacks counting captures (a food
    target respawned by n_coop pursuers) and poison touches on the instance."""
    from pettingzoo.sisl.waterworld import waterworld_base

    base = waterworld_base.WaterworldBase
    separate, poison = base.pursuer_evader_separate_callback, base.pursuer_poison_begin_callback

    def counted_separate(self, arbiter, space, data):
        self.captures += arbiter.shapes[1].counter >= self.n_coop
        return separate(self, arbiter, space, data)

    def counted_poison(self, arbiter, space, data):
        self.poisoned += 1
        return poison(self, arbiter, space, data)

    base.pursuer_evader_separate_callback, base.pursuer_poison_begin_callback = counted_separate, counted_poison
    try:
        yield
    finally:
        base.pursuer_evader_separate_callback, base.pursuer_poison_begin_callback = separate, poison


def reference_state(world, n_food: int, n_poison: int):
    """Our `WaterworldState` (unbatched) read off the reference's pymunk bodies."""
    from envs.waterworld.waterworld import WaterworldState

    scale = world.pixel_scale

    def bodies(items):
        pos = np.array([[b.body.position.x, b.body.position.y] for b in items]) / scale
        vel = np.array([[b.body.velocity.x, b.body.velocity.y] for b in items]) / scale
        return jnp.asarray(pos, jnp.float32), jnp.asarray(vel, jnp.float32)

    (ap, av), (fp, fv), (pp, pv) = bodies(world.pursuers), bodies(world.evaders[:n_food]), bodies(world.poisons[:n_poison])
    zero = jnp.zeros((), jnp.int32)
    return WaterworldState(ap, av, fp, fv, pp, pv, zero, zero, zero)


def reference_statistics(policy: str, n_episodes: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Per-episode statistics of PettingZoo's Waterworld (parallel API), episode by episode."""
    from pettingzoo.sisl import waterworld_v4

    ours = unwrapped(ours_env())
    params = ours.resolve(None)
    scripted = jax.jit(lambda state: ours.scripted_actions(state, params))
    rng = np.random.default_rng(seed)
    k = ours.n_sensors
    out = {name: [] for name in STATISTICS}
    with counting_reference():
        env = waterworld_v4.parallel_env(**SETTING)
        for episode in range(n_episodes):
            obs, _ = env.reset(seed=seed * 100_003 + episode)
            world = env.unwrapped.env
            world.captures, world.poisoned = 0, 0
            totals = {name: 0.0 for name in ("return", "behaviour", "thrust", "encounters", "sensed")}
            for _ in range(SETTING["max_cycles"]):
                if policy == "scripted":
                    actions = np.asarray(scripted(reference_state(world, ours.n_food, ours.n_poison)))
                else:
                    actions = rng.uniform(-1.0, 1.0, (len(env.agents), 2))
                obs, rewards, _, _, _ = env.step({agent: actions[i].astype(np.float32) for i, agent in enumerate(env.agents)})
                stacked = np.stack([obs[a] for a in env.possible_agents])
                totals["return"] += np.mean(list(rewards.values()))
                totals["behaviour"] += np.mean(world.behavior_rewards)
                totals["thrust"] += np.mean(0.5 * np.minimum(np.linalg.norm(0.5 * actions, axis=-1), 0.5))
                totals["encounters"] += stacked[:, 8 * k].mean()
                totals["sensed"] += np.any(stacked[:, 2 * k : 3 * k] < 1.0, axis=-1).mean()
            steps = SETTING["max_cycles"]
            out["return"].append(totals["return"])
            out["return_thrust_once"].append(totals["behaviour"] - totals["thrust"])
            out["food"].append(world.captures)
            out["poison"].append(world.poisoned)
            out["encounters"].append(totals["encounters"])
            out["thrust"].append(totals["thrust"] / steps)
            out["food_sensed"].append(totals["sensed"] / steps)
        env.close()
    return {name: np.asarray(values, dtype=float) for name, values in out.items()}


def table(results: dict[tuple[str, str], dict[str, np.ndarray]], n_episodes: int) -> str:
    lines = [
        "| statistic | " + " | ".join(f"{env}, {policy}" for env, policy in results) + " |",
        "|---|" + "---:|" * len(results),
    ]
    for name, label in STATISTICS.items():
        cells = [f"{r[name].mean():.3f} ± {r[name].std():.3f}" for r in results.values()]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + f"\n\nMean ± std over {n_episodes} episodes of {SETTING['max_cycles']} steps.\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    results, seconds = {}, {}
    for policy in ("random", "scripted"):
        for name, measure in (("ours", our_statistics), ("PettingZoo", reference_statistics)):
            start = time.perf_counter()
            results[name, policy] = measure(policy, args.episodes)
            seconds[name, policy] = time.perf_counter() - start
    command = f"python -m experiments.chapter3.waterworld_reference --episodes {args.episodes}"
    text = f"# Waterworld: ours beside PettingZoo 1.25.0's waterworld_v4\n\n{SETTING}; `{command}`\n\n"
    text += table(results, args.episodes)
    text += "\nWall time (s): " + ", ".join(f"{e}, {p} {t:.1f}" for (e, p), t in seconds.items()) + f". Machine: {machine()}.\n"
    text += "What the numbers say: envs/README.md, Waterworld, 'Against the reference'.\n"
    print(text)
    args.out.write_text(text)


if __name__ == "__main__":
    main()
