"""Training throughput of this checkout against an earlier commit, side by side in one run.

    python benchmarks/before_after.py --base ed0bea6

The earlier commit's tree is exported (`git archive`) to a temporary folder, and each
measurement runs in a fresh Python process on one tree or the other, in alternation
(base, this checkout, base, ...), so that both see the same machine over the same minutes.
A measurement is that tree's own timer (`common.period_seconds`, before 2026-12-25
`train_throughput.marljax_seconds`, which did not donate the state and so also timed a copy
of the replay buffer: compare trees on either side of that change with care): frames per
second of one whole evaluation period of training (collection, update rounds, evaluation)
after the warm-up, compilation excluded, best of 2; the reported figure is the best of `--rounds`
processes, the order of the trees swapped from round to round. MADDPG and MD-MADDPG on
Cooperative Navigation with 2 agents (chapter 3), the thesis schedule (10 environments,
an update round every 100 frames, minibatches of 1,024) and 64-unit networks (MD-MADDPG:
encoder 64, M = H = E = 32, action selector 64), the reduced budget's. Writes benchmarks/results/before_after.md.
"""

from __future__ import annotations

import argparse
import datetime
import os
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import machine, versions, write_results  # noqa: E402

ROOT = Path(__file__).parent.parent
DEFAULT_OUT = Path(__file__).parent / "results" / "before_after.md"
ALGORITHMS = ("maddpg", "md_maddpg")
WARMUP = 1_100  # whole collections that hold a minibatch of 1,024

# Run inside the measured tree: its own TrainConfig (before the settings groups, the
# algorithms' sizes were plain fields; after, `replace` routes them to their group).
MEASURE = """
import dataclasses, sys
sys.path.insert(0, "benchmarks")
from marljax.config import TrainConfig
try:
    from common import period_seconds
except ImportError:  # a tree from before 2026-12-25
    from train_throughput import marljax_seconds as period_seconds
algo, frames, warmup = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
config = TrainConfig(env="cn", algo=algo, n_agents=2, total_steps=warmup + frames, learning_starts=warmup,
                     eval_every=frames, eval_episodes=10, actor_hidden=(64, 64), critic_hidden=(64, 64))
sizes = dict(encoder_hidden=(64,), embedding_size=32, context_size=32, memory_size=32, action_hidden=(64,))
config = config.replace(**sizes) if hasattr(config, "replace") else dataclasses.replace(config, **sizes)
print(frames / period_seconds(config))
"""


def export(revision: str, folder: Path) -> str:
    """The tree of `revision` in `folder`; returns the commit's short hash."""
    commit = subprocess.run(["git", "rev-parse", "--short", revision], cwd=ROOT, check=True, capture_output=True, text=True)
    archive = folder / "tree.tar"
    subprocess.run(["git", "archive", "--output", str(archive), revision], cwd=ROOT, check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(folder / "tree", filter="data")
    return commit.stdout.strip()


def measure(tree: Path, algo: str, frames: int) -> float:
    environment = {**os.environ, "PYTHONPATH": str(tree)}
    result = subprocess.run(
        [sys.executable, "-c", MEASURE, algo, str(frames), str(WARMUP)],
        cwd=tree,
        env=environment,
        check=True,
        capture_output=True,
        text=True,
    )
    return float(result.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--base", required=True, help="the earlier commit (any git revision)")
    parser.add_argument("--frames", type=int, default=20_000, help="training frames per measurement (multiple of 100)")
    parser.add_argument("--rounds", type=int, default=3, help="processes per tree and algorithm; the best is reported")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args()
    if args.frames < 100 or args.frames % 100:
        parser.error("--frames must be a positive multiple of 100")
    if args.rounds < 1:
        parser.error("--rounds must be >= 1")
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, check=True, capture_output=True, text=True)
    dirty = subprocess.run(["git", "status", "--porcelain"], cwd=ROOT, check=True, capture_output=True, text=True).stdout
    current = head.stdout.strip() + (" with uncommitted changes" if dirty.strip() else "")
    with tempfile.TemporaryDirectory() as folder:
        base = export(args.base, Path(folder))
        trees = {"base": Path(folder) / "tree", "current": ROOT}
        fps = {(tree, algo): [] for tree in trees for algo in ALGORITHMS}
        for round_ in range(args.rounds):
            order = list(trees.items()) if round_ % 2 == 0 else list(trees.items())[::-1]  # neither tree always first
            for algo in ALGORITHMS:
                for tree, path in order:
                    fps[tree, algo].append(measure(path, algo, args.frames))
                    print(f"round {round_ + 1}: {tree} {algo} {fps[tree, algo][-1]:,.0f} frames/s", flush=True)
    rows = []
    for algo in ALGORITHMS:
        before, after = max(fps["base", algo]), max(fps["current", algo])
        spread = ", ".join(f"{x:,.0f}" for x in fps["base", algo]), ", ".join(f"{x:,.0f}" for x in fps["current", algo])
        rows.append(f"| {algo} | {before:,.0f} | {after:,.0f} | {after / before:.3f}x | {spread[0]} | {spread[1]} |")
    lines = [
        "# Training throughput before and after a change, side by side",
        "",
        f"Measured {datetime.date.today().isoformat()} on {machine()}.",
        f"Versions: {versions()}.",
        f"Base: commit {base}; current: {current}. Cooperative Navigation, 2 agents, the thesis schedule (10 environments,"
        " an update round every 100 frames, minibatches of 1,024), 64-unit networks (MD-MADDPG: encoder 64,"
        f" M = H = E = 32, action selector 64); frames per second of one training period of {args.frames:,} frames"
        f" after a {WARMUP:,}-frame warm-up, compilation excluded, best of 2 within a process and best of"
        f" {args.rounds} processes per tree, the trees in alternation (base first in odd rounds, current first in even ones).",
        "",
        "| algorithm | base frames / s | current frames / s | current / base | base, every process | current, every process |",
        "|---|---:|---:|---:|---|---|",
        *rows,
    ]
    write_results(args.out, lines)


if __name__ == "__main__":
    main()
