"""MD-MADDPG against MADDPG: training throughput with the thesis's sizes, in one run, and
the cost of the sequential memory scan.

Cooperative Navigation with 2 agents (chapter 3's setting), the thesis schedule (10
environments collect 100 transitions, then one update round on a minibatch of 1,024
from a buffer of 10^6) and section 3.4.2's networks: MADDPG actors (512, 256), MD-MADDPG
encoder 512, M = H = E = 200, action selector 256; critics (1024, 512, 256) for both.
Frames (collected transitions) per second of whole training, compilation excluded,
best of 2.

The memory scan: one collection step of the 10 environments, with the agents acting
in turn through the memory (`networks.step`, a scan over agents) against the same
actors evaluated for all agents at once at given memories (`networks.policy`, what the
update does); their difference is the price of the sequential order, reported as a
share of the collection step (actors, exploration, environment, buffer) and of a whole
training iteration (100 transitions and one update round).
Writes benchmarks/results/memory_cost.md.
"""

from __future__ import annotations

import argparse
import datetime
import sys
from pathlib import Path

import jax

from marljax.config import TrainConfig
from marljax.train import make_trainer

sys.path.insert(0, str(Path(__file__).parent))
from common import best_time, machine, period_seconds, versions, write_results  # noqa: E402
from train_throughput import SCHEDULES  # noqa: E402

DEFAULT_OUT = Path(__file__).parent / "results" / "memory_cost.md"
WARMUP = SCHEDULES["thesis"].warmup  # the fewest whole collections that hold a minibatch


def config(algo: str, frames: int) -> TrainConfig:
    return TrainConfig(
        env="cn",
        algo=algo,
        n_agents=2,
        total_steps=WARMUP + frames,
        learning_starts=WARMUP,
        eval_every=frames,
        eval_episodes=10,
    )


def scan_cost(cfg: TrainConfig) -> dict[str, float]:
    """Seconds of: the sequential actors over the B environments, the same actors all at
    once, one whole collection step (`Trainer.collect`: sequential actors, exploration,
    environments, buffer)."""
    trainer = make_trainer(cfg)
    state = jax.block_until_ready(jax.jit(trainer.init)(jax.random.key(0)))
    networks = trainer.networks
    sequential = jax.jit(jax.vmap(networks.step, in_axes=(None, 0, 0, 0)))
    _, memories, _ = sequential(state.actor, state.obs, state.carry, state.masks)
    parallel = jax.jit(networks.policy)
    collection_step = jax.jit(lambda state: trainer.collect(state, 1))  # the learner's own collection
    return {
        "sequential": best_time(sequential, state.actor, state.obs, state.carry, state.masks),
        "parallel": best_time(parallel, state.actor, state.obs, memories, state.masks),
        "step": best_time(collection_step, state),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=10_000, help="training frames per measurement (multiple of 100)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args()
    if args.frames < 100 or args.frames % 100:
        parser.error("--frames must be a positive multiple of 100")

    fps = {algo: args.frames / period_seconds(config(algo, args.frames)) for algo in ("maddpg", "md_maddpg")}
    for algo, value in fps.items():
        print(f"{algo}: {value:,.0f} frames/s", flush=True)
    cost = scan_cost(config("md_maddpg", args.frames))
    iteration = 100 / fps["md_maddpg"]  # seconds per 100 transitions and one update round
    extra = max(cost["sequential"] - cost["parallel"], 0.0)
    lines = [
        "# MD-MADDPG against MADDPG: throughput and the cost of the memory scan",
        "",
        f"Measured {datetime.date.today().isoformat()} on {machine()}.",
        f"Versions: {versions()}.",
        "Cooperative Navigation, 2 agents, the thesis schedule and section 3.4.2's networks (MADDPG actors 512-256;"
        " MD-MADDPG encoder 512, M = H = E = 200, action selector 256; critics 1024-512-256); frames per second of"
        f" whole training over {args.frames:,} frames after a {WARMUP:,}-frame warm-up, compilation excluded, best of 2 consecutive periods (the state donated, as in a run).",
        "",
        "| algorithm | frames / s | cost / MADDPG |",
        "|---|---:|---:|",
        f"| MADDPG | {fps['maddpg']:,.0f} | 1.00x |",
        f"| MD-MADDPG | {fps['md_maddpg']:,.0f} | {fps['maddpg'] / fps['md_maddpg']:.2f}x |",
        "",
        "One collection step of the 10 environments (best of 50 calls):",
        "",
        "| part | ms |",
        "|---|---:|",
        f"| actors in turn through the memory (scan over agents) | {cost['sequential'] * 1e3:.3f} |",
        f"| the same actors all at once at given memories | {cost['parallel'] * 1e3:.3f} |",
        f"| whole collection step (actors, exploration, environments, buffer) | {cost['step'] * 1e3:.3f} |",
        "",
        f"The sequential order costs {extra * 1e3:.3f} ms per step over evaluating the agents at once:"
        f" {100 * extra / cost['step']:.1f}% of a collection step and {100 * extra * 10 / iteration:.1f}% of a"
        " training iteration (10 collection steps and one update round). The memory actors themselves take"
        f" {100 * cost['sequential'] / cost['step']:.0f}% of the collection step.",
    ]
    write_results(args.out, lines)


if __name__ == "__main__":
    main()
