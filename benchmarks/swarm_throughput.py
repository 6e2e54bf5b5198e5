"""Swarm task throughput: marljax's chapter 4 tasks, and mpe2's Formation and Line, in one run.

Every swarm task (`navigation_control`, `formation_control`, `line_control`,
`pack_control`) at N = 4 and N = 10 agents, B parallel environments (`envs.VecEnv`),
random discrete actions drawn before the rollout, 100 steps per rollout (episodes of
50 steps, 25 for Navigation: random agents never solve a task, so every episode runs to
its step cap), env-steps per second (one step of one environment counts 1), best of 3
timed runs after one that compiles, as `envs.throughput.best_times` times them.

The peers: mpe2 1.2's `simple_formation_v2` and `simple_line_v2` (`parallel_env`, N,
`max_cycles=50`, `terminate_on_success=True`: the thesis's settings, under which our
tasks equal them step for step, tests/test_swarm.py), numpy and one environment at a
time, so their rate does not depend on B. They run in this process after the JAX
runs, on the same random actions' distribution.

The matching: every step of Formation and Line matches agents to goal points (Navigation
matches them for its success test)
with `envs.core.geometry.hungarian_assignment`; its cost is timed alone on random
`[N, N, B]` costs and given as a share of the Formation step at the same N and B.

Writes benchmarks/results/swarm_throughput.md. Run with `make bench`, or alone with
`.venv/bin/python benchmarks/swarm_throughput.py` (mpe2 is in the test lock too).
"""

from __future__ import annotations

import datetime
import importlib
import sys
from collections.abc import Callable
from pathlib import Path

import jax

import envs
from envs.core.geometry import hungarian_assignment
from envs.throughput import best_times, jax_runner, make_rollout, rollout_inputs

sys.path.insert(0, str(Path(__file__).parent))
from common import machine, parallel_env_runner, rollout_parser, versions, write_results  # noqa: E402

TASKS = ("navigation_control", "formation_control", "line_control", "pack_control")
MPE2_PEERS = {"formation_control": "simple_formation_v2", "line_control": "simple_line_v2"}
DEFAULT_OUT = Path(__file__).parent / "results" / "swarm_throughput.md"


def mpe2_runner(task: str, n_agents: int, n_steps: int) -> Callable[[int], object]:
    """mpe2's version of `task`: its parallel API, one environment, reset when the episode ends."""
    module = importlib.import_module(f"mpe2.{MPE2_PEERS[task]}")
    env = module.parallel_env(N=n_agents, max_cycles=50, terminate_on_success=True, continuous_actions=False)
    return parallel_env_runner(env, n_steps)


def matching_runner(n_agents: int, batch: int, repeats: int) -> Callable[[int], object]:
    """The Hungarian matching alone, on random `[N, N, B]` costs (one draw per round)."""
    match = jax.jit(hungarian_assignment)
    costs = [jax.random.uniform(jax.random.key(i), (n_agents, n_agents, batch)) for i in range(repeats + 1)]
    return jax_runner(match, [(cost,) for cost in costs])


def main() -> None:
    parser = rollout_parser(__doc__.split("\n")[0], DEFAULT_OUT)
    args = parser.parse_args()
    if min(args.n_agents) < 3 or min(args.batch_sizes) < 1 or args.n_steps < 1 or args.repeats < 1:
        parser.error("--n-agents must be >= 3 (Pack Control's minimum); batch sizes, --n-steps and --repeats >= 1")

    rows, matching = [], []
    for n_agents in args.n_agents:
        for batch in args.batch_sizes:
            runs = {}
            for task in TASKS:
                venv = envs.VecEnv(envs.make(task, n_agents=n_agents), batch)
                inputs = [rollout_inputs(venv, args.n_steps, seed) for seed in range(args.repeats + 1)]
                runs[task] = jax_runner(make_rollout(venv), inputs)
            runs["matching"] = matching_runner(n_agents, batch, args.repeats)
            seconds = best_times(runs, args.repeats)
            peers = {task: mpe2_runner(task, n_agents, args.n_steps) for task in MPE2_PEERS}
            peer_seconds = best_times(peers, args.repeats)
            for task in TASKS:
                rate = batch * args.n_steps / seconds[task]
                peer = args.n_steps / peer_seconds[task] if task in peer_seconds else None
                rows.append((task, n_agents, batch, rate, peer))
                print(f"{task} N={n_agents} B={batch}: {rate:,.0f}" + (f", mpe2 {peer:,.0f}" if peer else ""), flush=True)
            step = seconds["formation_control"] / args.n_steps
            matching.append((n_agents, batch, seconds["matching"], step))

    lines = [
        "# Swarm task throughput: the chapter 4 tasks, and mpe2's Formation and Line",
        "",
        f"Measured {datetime.date.today().isoformat()} on {machine()}.",
        f"Versions: {versions()}.",
        f"Random discrete actions, {args.n_steps} steps per rollout (episodes of 50 steps, Navigation 25; random"
        " agents never solve a task, so every episode runs to its cap), env-steps per second, best of"
        f" {args.repeats} after compilation, each timed run as many back-to-back rollouts as fill 50 ms, all in this"
        " one run (`benchmarks/swarm_throughput.py`). marljax is `envs.VecEnv` over B environments; mpe2 1.2 is"
        " `parallel_env(N, max_cycles=50, terminate_on_success=True)`, one environment (numpy and scipy), so its rate"
        " does not grow with B.",
        "",
        "| task | N | B | marljax | mpe2 | marljax / mpe2 |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for task, n_agents, batch, rate, peer in rows:
        peer_cells = f"{peer:,.0f} | {rate / peer:,.1f}x" if peer else "- | -"
        lines.append(f"| {task} | {n_agents} | {batch} | {rate:,.0f} | {peer_cells} |")
    lines += [
        "",
        "## The Hungarian matching's cost",
        "",
        "`envs.core.geometry.hungarian_assignment` alone on random `[N, N, B]` costs (jitted), against one"
        " `formation_control` step of B environments (from the rollouts above; the step includes one matching)."
        " The matching alone is timed as one jitted call, whose dispatch (tens of microseconds) the steps inside a"
        " rollout's `lax.scan` do not pay: at B = 1 that overhead is most of it, and the share overstates the cost.",
        "",
        "| N | B | matching (ms) | Formation step (ms) | share of the step |",
        "|---:|---:|---:|---:|---:|",
    ]
    for n_agents, batch, match_seconds, step_seconds in matching:
        share = match_seconds / step_seconds
        lines.append(f"| {n_agents} | {batch} | {1e3 * match_seconds:.3f} | {1e3 * step_seconds:.3f} | {share:.0%} |")
    write_results(args.out, lines)


if __name__ == "__main__":
    main()
