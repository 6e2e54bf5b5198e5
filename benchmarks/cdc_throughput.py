"""CDC's cost: training throughput against MADDPG, the heat kernel's share, and the routes to it.

1. Training frames (collected transitions) per second of CDC and MADDPG on Formation
   Control with 4 and 10 agents, one run each, in this one process: the thesis's schedule
   (10 environments, one update round per 100 frames, minibatches of 1,024, a buffer of
   10^6) and section 4.3.2's 64-unit networks (MADDPG's actors and critics (64, 64)); one
   evaluation period of `--frames` frames after the warm-up, compilation excluded.
2. The heat kernel's share of an update round: CDC's round against the same round with
   the heat kernel replaced by uniform weights (`aggregation="mean"`, the same networks).
3. The grid H(p_k), k = 1..300, dp = 0.05, for B = 1,024 graphs of N = 4 (forward) and H* at
   the critical times with its gradient (value and gradient of a scalar of H*), by:
   one `jax.scipy.linalg.expm` then 300 multiplications in a `lax.scan`; one `expm` per
   grid point; `eigh` (eq. 4.4); and marljax's two routes (`heat_kernel.METHODS`). Each is
   checked against scipy.linalg.expm in float64 on 8 of the graphs.
4. `--full-run`: the wall time of one whole thesis-schedule CDC run on Formation with 4
   agents (50,000 episodes of 50 steps: 2.5 million frames, 25,000 update rounds),
   compilation included, against the target of 10 minutes.

Writes benchmarks/results/cdc.md (or --out).
"""

from __future__ import annotations

import argparse
import datetime
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from marljax.algorithms import heat_kernel as hk
from marljax.config import TrainConfig
from marljax.train import make_trainer

sys.path.insert(0, str(Path(__file__).parent))
from common import best_time, frames_per_second, machine, versions, write_results  # noqa: E402

DEFAULT_OUT = Path(__file__).parent / "results" / "cdc.md"
GRID_STEP, GRID_POINTS, THRESHOLD, BATCH = 0.05, 300, 0.05, 1024


def config(algo: str, n_agents: int, frames: int, **changes) -> TrainConfig:
    warmup = 1_100  # the fewest whole collections that hold a minibatch of 1,024
    return TrainConfig(
        env="formation_control",
        algo=algo,
        n_agents=n_agents,
        total_steps=warmup + frames,
        learning_starts=warmup,
        eval_every=frames,
        batch_size=BATCH,
        buffer_size=1_000_000,
        eval_episodes=10,
        actor_hidden=(64, 64),
        critic_hidden=(64, 64),
    ).replace(**changes)


def update_round_seconds(cfg: TrainConfig) -> float:
    trainer = make_trainer(cfg)
    state = jax.block_until_ready(jax.jit(trainer.init)(jax.random.key(0)))
    update = jax.jit(lambda state: trainer.update(state)[0].replace(buffer=()))
    return best_time(update, state, repeats=20)


def random_graphs(n_agents: int) -> jax.Array:
    logits = jax.random.uniform(jax.random.key(0), (BATCH, n_agents, n_agents), minval=-4, maxval=4)
    return jax.nn.sigmoid((logits + jnp.swapaxes(logits, -1, -2)) / 2)


def grid_routes() -> dict:
    """name -> (grid forward, H* value and gradient): functions of edge weights [B, N, N]."""

    def scan_grid(laplacian):  # one expm, then 300 multiplications in sequence
        kernel = hk.step_kernel(laplacian, GRID_STEP)
        eye = jnp.broadcast_to(jnp.eye(laplacian.shape[-1]), laplacian.shape)
        _, grid = jax.lax.scan(lambda h, _: (h @ kernel, h @ kernel), eye, None, GRID_POINTS)
        return jnp.moveaxis(grid, 0, -3)

    def per_point_grid(laplacian):  # an expm at every grid point
        times = GRID_STEP * jnp.arange(1, GRID_POINTS + 1)
        return jnp.moveaxis(jax.vmap(lambda p: jax.scipy.linalg.expm(-p * laplacian))(times), 0, -3)

    def eigh_grid(laplacian):
        return hk.spectral_grid(*jnp.linalg.eigh(laplacian), GRID_STEP, GRID_POINTS)

    def selected(grid_of):
        """H* from a whole grid, differentiable through it (what autodiff of that route costs)."""

        def h_star(weights):
            grid = grid_of(hk.normalised_laplacian(weights))
            index, stable = hk.first_stable_on(jax.lax.stop_gradient(grid), THRESHOLD)
            picked = jnp.take_along_axis(grid, (index - 1)[..., None, :, :], axis=-3)[..., 0, :, :]
            return jnp.where(stable, picked, 0.0)

        return h_star

    routes = {
        "one expm, then a scan of 300 products": scan_grid,
        "an expm per grid point": per_point_grid,
        "eigh, eq. 4.4 (autodiff through eigh)": eigh_grid,
    }
    out = {name: (lambda w, g=grid: g(hk.normalised_laplacian(w)), selected(grid)) for name, grid in routes.items()}
    for method in hk.METHODS:
        out[f"marljax {method!r}"] = (
            lambda w, m=method: hk.heat_kernel_grid(hk.normalised_laplacian(w), GRID_STEP, GRID_POINTS, m),
            lambda w, m=method: hk.stable_heat_kernel(w, GRID_STEP, GRID_POINTS, THRESHOLD, m),
        )
    return out


def reference_h_star(weights: np.ndarray) -> np.ndarray:
    degree = weights.sum(-1)
    scale = np.diag(degree**-0.5)
    laplacian = scale @ (np.diag(degree) - weights) @ scale
    grid = np.stack([scipy.linalg.expm(-GRID_STEP * k * laplacian) for k in range(1, GRID_POINTS + 1)])
    rel = np.abs(grid[1:] - grid[:-1]) / np.abs(grid[:-1])
    passes = rel < THRESHOLD
    index = passes.argmax(0)
    return np.where(passes.any(0), np.take_along_axis(grid[:-1], index[None], 0)[0], 0.0)


def timed(fn, *args) -> float:
    """Best of 5 calls after the compiling one, or that one call again where it took over 2 s
    (an `expm` per grid point with its gradient takes about 10 s)."""
    start = time.perf_counter()
    jax.block_until_ready(fn(*args))
    if time.perf_counter() - start > 2.0:
        return best_time(fn, *args, repeats=1)
    return best_time(fn, *args, repeats=5)


def grid_table(n_agents: int) -> list[str]:
    weights = random_graphs(n_agents)
    reference = np.stack([reference_h_star(np.asarray(w, np.float64)) for w in weights[:8]])
    lines = [
        f"| route (B = {BATCH:,} graphs, N = {n_agents}, P = {GRID_POINTS}) | grid, forward (ms) | H* value and gradient (ms) |"
        " max abs error of H* against scipy (float64 expm, 8 graphs) | gradient finite on a degenerate graph |",
        "|---|---:|---:|---:|---|",
    ]
    degenerate = jnp.full((1, n_agents, n_agents), 0.5)  # every weight equal: repeated eigenvalues
    for name, (grid, h_star) in grid_routes().items():
        forward = timed(jax.jit(grid), weights)
        value_and_grad = jax.jit(jax.value_and_grad(lambda w, f=h_star: jnp.sum(jnp.sin(3.0 * f(w)))))
        both = timed(value_and_grad, weights)
        error = float(np.abs(np.asarray(jax.jit(h_star)(weights[:8])) - reference).max())
        finite = bool(jnp.all(jnp.isfinite(value_and_grad(degenerate)[1])))
        lines.append(f"| {name} | {forward * 1e3:,.1f} | {both * 1e3:,.1f} | {error:.1e} | {'yes' if finite else 'no'} |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=20_000, help="frames in the measured period (a multiple of 100)")
    parser.add_argument("--full-run", action="store_true", help="also time one whole thesis-schedule CDC run (N = 4)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args()
    started = time.perf_counter()
    lines = [
        "# CDC's cost",
        "",
        f"Measured {datetime.date.today()} on {machine()} ({versions()}), by `benchmarks/cdc_throughput.py"
        f"{' --full-run' if args.full_run else ''}`.",
        "",
        "## Training throughput, CDC against MADDPG (Formation Control)",
        "",
        f"Thesis schedule: 10 environments, one update round per 100 frames, minibatches of 1,024, buffer 10^6; 64-unit"
        f" networks (CDC: section 4.3.2's defaults; MADDPG: actors and critics (64, 64)). Frames per second over one"
        f" period of {args.frames:,} frames after the warm-up, compilation excluded, best of 2.",
        "",
        "| agents | MADDPG (frames/s) | CDC (frames/s) | CDC / MADDPG | CDC update round (ms)"
        " | same round, uniform weights (ms) | heat kernel's share |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for n in (4, 10):
        maddpg = frames_per_second(config("maddpg", n, args.frames))
        cdc = frames_per_second(config("cdc", n, args.frames))
        with_kernel = update_round_seconds(config("cdc", n, args.frames))
        uniform = update_round_seconds(config("cdc", n, args.frames, aggregation="mean"))
        share = 1 - uniform / with_kernel
        lines.append(
            f"| {n} | {maddpg:,.0f} | {cdc:,.0f} | {cdc / maddpg:.2f} | {with_kernel * 1e3:,.1f} | {uniform * 1e3:,.1f} |"
            f" {share:.0%} |"
        )
        print(lines[-1], flush=True)
        if n == 4:
            rate_at_4, share_at_4 = cdc, share
    lines += [
        "",
        f"At {rate_at_4:,.0f} frames/s one thesis-schedule CDC run on Formation with 4 agents (2.5 million frames) would"
        f" take about {2_500_000 / rate_at_4 / 60:.0f} minutes here (extrapolated from the period above, not run;"
        f" `--full-run` runs it), against the target of 10 minutes; the heat kernel is {share_at_4:.0%} of an update round.",
    ]
    lines += ["", "## The heat kernel's routes", ""]
    with jax.enable_x64(False):
        lines += grid_table(4)
    if args.full_run:
        cfg = TrainConfig(
            env="formation_control",
            algo="cdc",
            n_agents=4,
            total_steps=2_500_000,
            learning_starts=50_000,
            eval_every=50_000,
            eval_episodes=10,
            final_eval_episodes=100,
        )
        trainer = make_trainer(cfg)
        start = time.perf_counter()
        _, metrics = jax.block_until_ready(jax.jit(trainer.train)(jax.random.key(1)))
        seconds = time.perf_counter() - start
        lines += [
            "",
            "## One thesis-schedule run",
            "",
            f"CDC on Formation Control with 4 agents, 50,000 episodes of 50 steps (2,500,000 frames, 24,500 update rounds"
            f" after a warm-up of 50,000 frames), minibatches of 1,024, evaluated every 50,000 frames (10 episodes):"
            f" {seconds / 60:.1f} minutes, compilation included (target: under 10; the thesis: about 8.3 hours on a"
            f" GTX TITAN X). Last evaluation return: {float(metrics['eval_return'][-1]):.2f}.",
        ]
    lines += ["", f"Whole benchmark: {(time.perf_counter() - started) / 60:.1f} minutes."]
    write_results(args.out, lines)


if __name__ == "__main__":
    main()
