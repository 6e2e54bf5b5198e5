"""What the benchmarks share: the machine's description, timing, and writing the results."""

from __future__ import annotations

import argparse
import functools
import time
from pathlib import Path

import jax

from marljax.report import machine
from marljax.train import make_trainer

__all__ = ["best_time", "frames_per_second", "machine", "parallel_env_runner", "quote_in_readme", "versions", "write_results"]

README = Path(__file__).parent.parent / "README.md"


def versions() -> str:
    from importlib.metadata import PackageNotFoundError, version

    found = []
    for package in ("jax", "jaxlib", "flax", "optax", "flashbax", "jaxmarl", "vmas", "torch", "benchmarl", "torchrl", "mpe2"):
        try:
            found.append(f"{package} {version(package)}")
        except PackageNotFoundError:
            pass
    return ", ".join(found)


def best_time(fn, *args, repeats: int = 50) -> float:
    """The best wall time of `repeats` calls of `fn(*args)`, after a first call that compiles."""
    jax.block_until_ready(fn(*args))
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - start)
    return min(times)


def frames_per_second(cfg, timings: dict | None = None) -> float:
    """Training frames (collected transitions) per second over one evaluation period after
    the warm-up, compiled first; best of 2. `timings` gets the compile's seconds."""
    trainer = make_trainer(cfg)
    state = jax.block_until_ready(jax.jit(trainer.init)(jax.random.key(0)))
    start = time.perf_counter()
    advance = jax.jit(functools.partial(trainer.advance, n_periods=1)).lower(state).compile()
    if timings is not None:
        timings["compile_seconds"] = time.perf_counter() - start
    seconds = []
    for _ in range(2):
        start = time.perf_counter()
        jax.block_until_ready(advance(state))
        seconds.append(time.perf_counter() - start)
    return cfg.eval_every / min(seconds)


def parallel_env_runner(env, n_steps: int):
    """`run(i)`: `n_steps` random discrete steps of a PettingZoo parallel environment (mpe2's),
    reset where its episode ends; the actions are drawn before, so the loop holds the
    environment alone."""
    import numpy as np

    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, 5, (n_steps, len(env.possible_agents)))

    def run(_):
        for t in range(n_steps):
            _, _, terminations, truncations, _ = env.step(dict(zip(env.possible_agents, map(int, actions[t]))))
            if any(truncations.values()) or any(terminations.values()):
                env.reset()

    return run


def rollout_parser(description: str, out: Path) -> argparse.ArgumentParser:
    """The options of the task-throughput scripts: team sizes, batch sizes, steps per
    rollout, timed repeats and the results file."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--n-agents", type=int, nargs="+", default=[4, 10])
    parser.add_argument("--batch-sizes", type=int, nargs="+", default=[1, 1024, 8192])
    parser.add_argument("--n-steps", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=out)
    return parser


def write_results(path: Path, lines: list[str]) -> None:
    """The results file, and the same lines on the terminal."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def quote_in_readme(marker: str, block: list[str]) -> None:
    """Rewrites what stands between README.md's `<!-- marker -->` and `<!-- /marker -->`."""
    start, end = f"<!-- {marker} -->\n", f"<!-- /{marker} -->"
    text = README.read_text()
    if start in text and end in text:
        head, rest = text.split(start, 1)
        README.write_text(head + start + "\n".join(block) + "\n" + end + rest.split(end, 1)[1])
