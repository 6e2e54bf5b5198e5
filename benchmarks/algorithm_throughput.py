"""Training throughput of the nine algorithms of table 4.1 on Formation Control with 4 agents.

Each algorithm as chapter 4 trains it (`experiments.chapter4.budgets`: section 4.3.2's
64-unit networks and each algorithm's chapter 4 settings; the thesis's schedule of 10
environments, one update round per 100 frames, minibatches of 1,024, a buffer of 10^6), one
run (one seed), in this one process: frames (collected transitions) per second over one
evaluation period of `--frames` frames after the warm-up, compilation excluded, best of 2
consecutive periods, the state donated as a run donates it (`common.frames_per_second`),
and the seconds XLA took to compile that period. The last column extrapolates one seed of
the thesis's Formation N = 4 budget (50,000 episodes of 50 steps: 2.5 million frames) from
the measured rate; it is not run.

Writes benchmarks/results/algorithm_throughput.md (or --out). `--algos` measures a subset.
"""

from __future__ import annotations

import argparse
import datetime
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(0, str(Path(__file__).parent.parent))
from common import frames_per_second, machine, versions, write_results  # noqa: E402

from experiments.chapter4 import budgets  # noqa: E402
from experiments.chapter4 import thesis_numbers as thesis  # noqa: E402

DEFAULT_OUT = Path(__file__).parent / "results" / "algorithm_throughput.md"
SETTING = ("formation_control", 4)
THESIS_FRAMES = 2_500_000  # table 4.1's Formation N = 4: 50,000 episodes of 50 steps
WARMUP = 1_100  # the fewest whole collections (of 10 environments) that hold a minibatch of 1,024


def config(algo: str, frames: int):
    """Chapter 4's thesis-budget cell of `algo` on Formation N = 4, cut to one seed and one
    measured period after the warm-up."""
    return budgets.get("thesis").config(
        *SETTING, algo, seeds=1, total_steps=WARMUP + frames, learning_starts=WARMUP, eval_every=frames, eval_episodes=10
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=5_000, help="frames in the measured period (a multiple of 100)")
    parser.add_argument("--algos", nargs="+", default=list(thesis.THESIS_ALGORITHMS), choices=thesis.THESIS_ALGORITHMS)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args()
    started = time.perf_counter()
    rows = {}
    for algo in args.algos:
        timings: dict = {}
        rows[algo] = frames_per_second(config(algo, args.frames), timings), timings["compile_seconds"]
        print(f"{algo}: {rows[algo][0]:,.0f} frames/s, compiled in {rows[algo][1]:.0f} s", flush=True)
    reference = rows.get("maddpg", (None,))[0]
    lines = [
        "# Training throughput of the nine algorithms (Formation Control, N = 4)",
        "",
        f"Measured {datetime.date.today()} on {machine()} ({versions()}), by `benchmarks/algorithm_throughput.py"
        f" --frames {args.frames}{'' if args.algos == list(thesis.THESIS_ALGORITHMS) else ' --algos ' + ' '.join(args.algos)}`.",
        "",
        "Chapter 4's configuration of each (64-unit networks, its chapter 4 settings; 10 environments, one update round"
        f" per 100 frames, minibatches of 1,024, buffer 10^6), one seed. Frames per second over one period of"
        f" {args.frames:,} frames after the warm-up, compilation excluded, best of 2 consecutive periods (the state donated, as in a run); the compile is the period's program.",
        "",
        "| algorithm | frames/s | / MADDPG | compile (s) | one seed of the thesis budget, extrapolated (min) |",
        "|---|---:|---:|---:|---:|",
    ]
    for algo, (rate, compile_seconds) in rows.items():
        ratio = f"{rate / reference:.2f}" if reference else "—"
        lines.append(
            f"| {thesis.ALGORITHM_LABELS[algo]} | {rate:,.0f} | {ratio} | {compile_seconds:.0f} |"
            f" {THESIS_FRAMES / rate / 60:,.0f} |"
        )
    lines += ["", f"Whole benchmark: {(time.perf_counter() - started) / 60:.1f} minutes."]
    write_results(args.out, lines)


if __name__ == "__main__":
    main()
