"""What the benchmarks share: the machine's description, timing, and writing the results."""

from __future__ import annotations

import argparse
import functools
import time
from pathlib import Path

import jax

from marljax.report import machine
from marljax.train import make_trainer

__all__ = ["best_time", "frames_per_second", "machine", "parallel_env_runner", "period_seconds", "quote_in_readme", "versions", "write_results"]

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


def period_seconds(cfg, seeds: int = 1, repeats: int = 2, timings: dict | None = None) -> float:
    """The best wall time of one evaluation period of training after the warm-up (collection,
    replay, updates, evaluation) of `seeds` runs vmapped, over `repeats` consecutive periods,
    compiled first; `timings` gets the compile's seconds. The state is donated from one period
    to the next, as `marljax.run` donates it: without that, each call first copies the replay
    buffer, timed as training, most where transitions are large. Alternating the two timers in
    one process on Formation N = 4 (algorithm_throughput's configs, 5,000-frame periods, alone
    on the 2-core AMD EPYC, 2026-12-25; an ad-hoc check, not kept in a results file): TarMAC
    (2,019 bytes a transition) 3,998 and 5,547 frames/s donated against 2,631 and 3,398 not;
    CDC 2,155 and 2,142 against 1,539 and 1,763; MADDPG 8,272 and 8,425 against 7,105 and
    9,600, no difference beyond the noise (results/before_after_timer.md: 1.03x on 2-agent
    CN). The periods may run past `cfg.total_steps`, which sets only how many a run has."""
    trainer = make_trainer(cfg)
    state = jax.block_until_ready(jax.jit(jax.vmap(trainer.init))(jax.random.split(jax.random.key(0), seeds)))
    start = time.perf_counter()
    advance = jax.jit(jax.vmap(functools.partial(trainer.advance, n_periods=1)), donate_argnums=0).lower(state).compile()
    if timings is not None:
        timings["compile_seconds"] = time.perf_counter() - start
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        state, _ = jax.block_until_ready(advance(state))
        times.append(time.perf_counter() - start)
    return min(times)


def frames_per_second(cfg, timings: dict | None = None) -> float:
    """Training frames (collected transitions) per second of one run: `period_seconds`'s best of 2."""
    return cfg.eval_every / period_seconds(cfg, timings=timings)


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
