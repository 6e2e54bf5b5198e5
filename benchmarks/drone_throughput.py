"""Drone environment throughput (chapter 5): env-steps per second at N = 4 and 10 drones.

`drones_normal` and `drones_extreme` (wind, low battery, partial observability and moving
targets: the condition with the most to compute; the other four differ from Normal only in
their params, and run its code), B parallel environments (`envs.VecEnv`) in {1, 1024, 8192},
random discrete actions drawn before the rollout, 100 steps per rollout (episodes of 75
steps: random drones almost never all land, so episodes run to the cap and the rollout
includes auto-resets), one step of one environment counting 1, best of 3 timed runs after
one that compiles (`envs.throughput.best_times`).

No peer runs beside it: the author's numpy environment
(emanuelepesce/unmanned-aerial-vehicles-marl-env) does not run as published (env-notes
section 5), and no other implementation of this environment exists.

Writes benchmarks/results/drone_throughput.md; `make bench` runs it.
"""

from __future__ import annotations

import datetime
import sys
from pathlib import Path

import envs
from envs.throughput import best_times, jax_runner, make_rollout, rollout_inputs

sys.path.insert(0, str(Path(__file__).parent))
from common import machine, rollout_parser, versions, write_results  # noqa: E402

CONDITIONS = ("drones_normal", "drones_extreme")
DEFAULT_OUT = Path(__file__).parent / "results" / "drone_throughput.md"


def main() -> None:
    parser = rollout_parser(__doc__.split("\n")[0], DEFAULT_OUT)
    args = parser.parse_args()
    if min(args.n_agents) < 1 or min(args.batch_sizes) < 1 or args.n_steps < 1 or args.repeats < 1:
        parser.error("--n-agents, batch sizes, --n-steps and --repeats must be >= 1")

    rows = []
    for n_agents in args.n_agents:
        for batch in args.batch_sizes:
            runs = {}
            for condition in CONDITIONS:
                venv = envs.VecEnv(envs.make(condition, n_agents=n_agents), batch)
                inputs = [rollout_inputs(venv, args.n_steps, seed) for seed in range(args.repeats + 1)]
                runs[condition] = jax_runner(make_rollout(venv), inputs)
            seconds = best_times(runs, args.repeats)
            rates = [batch * args.n_steps / seconds[condition] for condition in CONDITIONS]
            rows.append((n_agents, batch, *rates))
            print(f"N={n_agents} B={batch}: " + ", ".join(f"{c} {r:,.0f}" for c, r in zip(CONDITIONS, rates)), flush=True)

    lines = [
        "# Drone environment throughput (chapter 5)",
        "",
        f"Measured {datetime.date.today().isoformat()} on {machine()}.",
        f"Versions: {versions()}.",
        f"Random discrete actions, {args.n_steps} steps per rollout (episodes of 75 steps, auto-reset), env-steps per"
        f" second, best of {args.repeats} after compilation, each timed run as many back-to-back rollouts as fill"
        " 50 ms, all in this one run (`benchmarks/drone_throughput.py`), `envs.VecEnv` over B environments. The other"
        " four conditions run Normal's code with other params. No peer: the author's environment does not run as"
        " published.",
        "",
        "| N | B | " + " | ".join(f"`{c}`" for c in CONDITIONS) + " |",
        "|---:|---:|" + "---:|" * len(CONDITIONS),
    ]
    for n_agents, batch, *rates in rows:
        lines.append(f"| {n_agents} | {batch} | " + " | ".join(f"{rate:,.0f}" for rate in rates) + " |")
    write_results(args.out, lines)


if __name__ == "__main__":
    main()
