"""Environment throughput: marljax against JaxMARL, VMAS and mpe2, side by side in one run.

Cooperative Navigation with 3 agents, random discrete actions, 25-step episodes (the
peers' default, so that every framework resets equally often), B parallel
environments, 100 steps per rollout, actions drawn before the rollout. Env-steps per
second (one step of one environment counts 1), best of 3 timed runs after one that
compiles / warms up, each timed run being as many back-to-back rollouts as fill 50 ms
(as `timeit` does: one rollout of one environment lasts well under a millisecond); the
JAX frameworks take turns within each round of timing, and VMAS and mpe2 run right
after, each in a process of its own:

- marljax: `envs.VecEnv(envs.make("cn"), B)`, a reset and one `lax.scan` over the steps
  (observations carried, so they are computed every step), as `envs.throughput.make_rollout`;
- marljax vmap: the same environment, `jax.vmap` over its single-environment step;
- JaxMARL `MPE_simple_spread_v3`: `jax.vmap` over B, `lax.scan` over steps, the same;
- VMAS `simple_spread`: torch on the CPU, `num_envs = B`, reset when the episodes end;
- mpe2 `simple_spread_v4`: numpy, one environment (its rate does not depend on B:
  B environments would run one after another).

Writes a markdown table with the ratios into benchmarks/results/env_throughput.md, and
quotes it in README.md.
Run with `make bench` (installs the peers into .venv-bench).
"""

from __future__ import annotations

import argparse
import datetime
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp

import envs
from envs.throughput import best_times, jax_runner, make_rollout, rollout_inputs

sys.path.insert(0, str(Path(__file__).parent))
from common import machine, parallel_env_runner, quote_in_readme, versions, write_results  # noqa: E402

N_AGENTS, EPISODE = 3, 25
DEFAULT_OUT = Path(__file__).parent / "results" / "env_throughput.md"


def vmapped_runner(reset: Callable, step: Callable, batch: int, inputs: list) -> Callable[[int], object]:
    """A rollout of `jax.vmap` over single-environment functions `reset(key) -> (obs, state)`
    and `step(key, state, action [N]) -> (obs, state, reward [N])`, batch axis first."""

    @jax.jit
    def run(key_reset, step_keys, actions):
        obs, state = jax.vmap(reset)(jax.random.split(key_reset, batch))

        def body(carry, inputs):
            obs, state, total = carry
            key, action = inputs
            obs, state, reward = jax.vmap(step)(jax.random.split(key, batch), state, action)
            return (obs, state, total + reward), None

        (obs, _, total), _ = jax.lax.scan(body, (obs, state, jnp.zeros((batch, N_AGENTS))), (step_keys, actions))
        return obs, total

    return jax_runner(run, inputs)


def vmap_runner(venv: envs.VecEnv, inputs: list) -> Callable[[int], object]:
    """The same environment, `jax.vmap` over its single-environment step."""
    env = venv.env
    return vmapped_runner(env.reset, lambda key, state, action: env.step(key, state, action)[:3], venv.n_envs, inputs)


def jaxmarl_runner(venv: envs.VecEnv, inputs: list) -> Callable[[int], object]:
    import jaxmarl

    env = jaxmarl.make("MPE_simple_spread_v3", num_agents=N_AGENTS, max_steps=EPISODE)

    def step(key, state, action):
        obs, state, reward, _, _ = env.step(key, state, {agent: action[i] for i, agent in enumerate(env.agents)})
        return obs, state, jnp.stack([reward[agent] for agent in env.agents])

    return vmapped_runner(env.reset, step, venv.n_envs, inputs)


def vmas_runner(batch: int, n_steps: int) -> Callable[[int], object]:
    import torch
    import vmas

    torch.set_num_threads(os.cpu_count())
    env = vmas.make_env(
        "simple_spread", num_envs=batch, device="cpu", continuous_actions=False, max_steps=EPISODE, seed=0, n_agents=N_AGENTS
    )
    env.reset()
    actions = torch.randint(0, 5, (n_steps, N_AGENTS, batch))

    def run(_):
        for t in range(n_steps):
            _, _, dones, _ = env.step(list(actions[t]))
            if bool(dones.any()):  # every episode has the same length: they end together
                env.reset()

    return run


def mpe2_runner(n_steps: int) -> Callable[[int], object]:
    from mpe2 import simple_spread_v4

    return parallel_env_runner(simple_spread_v4.parallel_env(N=N_AGENTS, max_cycles=EPISODE, continuous_actions=False), n_steps)


PEER_RUNNERS = {"VMAS": vmas_runner, "mpe2": lambda batch, n_steps: mpe2_runner(n_steps)}


def peer_seconds(name: str, batch: int, n_steps: int, repeats: int) -> float:
    """Best time of a torch or numpy peer, in a process of its own: torch's OpenMP
    threads keep spinning after their work, and in this process they would take a core
    from the JAX runs."""
    command = [sys.executable, __file__, "--peer", name, "--batch-sizes", str(batch), "--n-steps", str(n_steps)]
    command += ["--repeats", str(repeats)]
    return float(subprocess.run(command, capture_output=True, text=True, check=True).stdout.split()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--batch-sizes", type=int, nargs="+", default=[1, 64, 1024, 8192])
    parser.add_argument("--n-steps", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="results file; the default one is also quoted in README.md")
    parser.add_argument("--peer", choices=sorted(PEER_RUNNERS), help=argparse.SUPPRESS)  # worker mode
    args = parser.parse_args()
    if min(args.batch_sizes) < 1 or args.n_steps < 1 or args.repeats < 1:
        parser.error("batch sizes, --n-steps and --repeats must be >= 1")
    if args.peer:
        print(best_times({args.peer: PEER_RUNNERS[args.peer](args.batch_sizes[0], args.n_steps)}, args.repeats)[args.peer])
        return

    rows = []
    for batch in args.batch_sizes:
        venv = envs.VecEnv(envs.make("cn", n_agents=N_AGENTS, max_steps=EPISODE), batch)
        inputs = [rollout_inputs(venv, args.n_steps, seed) for seed in range(args.repeats + 1)]
        runs = {
            "marljax": jax_runner(make_rollout(venv), inputs),
            "marljax staggered": jax_runner(make_rollout(venv, staggered=True), inputs),
            "marljax vmap": vmap_runner(venv, inputs),
            "JaxMARL": jaxmarl_runner(venv, inputs),
        }
        seconds = best_times(runs, args.repeats)
        seconds.update({name: peer_seconds(name, batch, args.n_steps, args.repeats) for name in PEER_RUNNERS})
        rates = {name: (1 if name == "mpe2" else batch) * args.n_steps / t for name, t in seconds.items()}
        rows.append((batch, rates))
        print(f"B={batch}: " + ", ".join(f"{k} {v:,.0f}" for k, v in rates.items()), flush=True)

    lines = [
        "# Environment throughput: Cooperative Navigation, 3 agents",
        "",
        f"Measured {datetime.date.today().isoformat()} on {machine()}.",
        f"Versions: {versions()}.",
        f"Random discrete actions, {EPISODE}-step episodes, {args.n_steps} steps per rollout, env-steps per second,"
        f" best of {args.repeats} after compilation, each timed run as many back-to-back rollouts as fill 50 ms;"
        " all measured in this one run (`make bench`), the JAX ones taking"
        " turns within each round of timing so that they meet the same machine, VMAS and mpe2 right after in"
        " processes of their own (torch's spinning OpenMP threads would otherwise take a core from the JAX runs)."
        " Actions are drawn before each rollout, so the timed loop holds the environment alone.",
        "mpe2 steps one environment: its rate does not grow with B (B environments would run one after another).",
        "",
        "`marljax` is `VecEnv` (structure of arrays, batch axis last inside). All its episodes start together and so"
        " end together, as in training with fixed-length episodes: the auto-reset, under `lax.cond`, then runs on 4"
        " steps in 100. `marljax staggered` starts each environment at a random time of its episode, so that some"
        " episode ends on nearly every step and the reset runs on nearly every step (the worst case; JaxMARL's"
        " vmapped auto-reset computes a reset on every step whatever happens). `marljax vmap` is `jax.vmap` over"
        " the single-environment step of the same environment (batch axis first; its reset becomes a select that"
        " runs on every step).",
        "",
        *markdown_table(rows, FULL_COLUMNS),
    ]
    write_results(args.out, lines)
    if args.out == DEFAULT_OUT:
        quote_in_readme("env-throughput", markdown_table(rows, README_COLUMNS))


def _fastest_peer(rates: dict) -> float:
    return max(rates["JaxMARL"], rates["VMAS"], rates["mpe2"])


def _rate(name: str):
    return name, lambda rates: f"{rates[name]:,.0f}"


def _ratio(header: str, numerator: str, denominator):
    divide = denominator if callable(denominator) else (lambda rates: rates[denominator])
    return header, lambda rates: f"{rates[numerator] / divide(rates):.1f}x"


FULL_COLUMNS = [
    *map(_rate, ["marljax", "marljax staggered", "marljax vmap", "JaxMARL", "VMAS", "mpe2"]),
    _ratio("/ JaxMARL", "marljax", "JaxMARL"),
    _ratio("/ VMAS", "marljax", "VMAS"),
    _ratio("/ mpe2", "marljax", "mpe2"),
    _ratio("/ fastest peer", "marljax", _fastest_peer),
    _ratio("staggered / fastest peer", "marljax staggered", _fastest_peer),
    _ratio("VecEnv / vmap", "marljax", "marljax vmap"),
]
README_COLUMNS = [
    *map(_rate, ["marljax", "marljax staggered", "JaxMARL", "VMAS", "mpe2"]),
    _ratio("/ fastest peer", "marljax", _fastest_peer),
    _ratio("staggered / fastest peer", "marljax staggered", _fastest_peer),
]


def markdown_table(rows: list, columns: list) -> list[str]:
    """Lines of a markdown table: a row per batch size, a column per (header, format)."""
    lines = ["| B | " + " | ".join(header for header, _ in columns) + " |", "|---:" * (len(columns) + 1) + "|"]
    for batch, rates in rows:
        lines.append(f"| {batch} | " + " | ".join(cell(rates) for _, cell in columns) + " |")
    return lines


if __name__ == "__main__":
    main()
