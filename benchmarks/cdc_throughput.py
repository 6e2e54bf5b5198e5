"""CDC's cost: training throughput against MADDPG, where an update round goes, and the heat kernel's routes.

1. Training frames (collected transitions) per second of CDC and MADDPG on Formation
   Control with 4 and 10 agents, one run each, in this one process: the thesis's schedule
   (10 environments, one update round per 100 frames, minibatches of 1,024, a buffer of
   10^6) and section 4.3.2's 64-unit networks (MADDPG's actors and critics (64, 64)); one
   evaluation period of `--frames` frames after the warm-up, compilation excluded.
2. The share of an update round that the heat kernel and the edge network phi_s take:
   CDC's round against the same round with uniform weights in place of the heat kernel
   (`aggregation="mean"`, the same networks; the edge weights are then unused, so XLA
   drops phi_s with them);
   and where the round goes: its floating-point operations by XLA's count and its time,
   with CDC's parts removed in turn (`ROUND_VARIANTS`), against MADDPG's round.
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
THESIS_FRAMES = 2_500_000  # one thesis-schedule run on Formation: 50,000 episodes of 50 steps
THESIS_ROUNDS = THESIS_FRAMES // TrainConfig.update_every  # section 4.3.2: one update round per 100 frames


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


def update_round(cfg: TrainConfig) -> tuple[float, float]:
    """(seconds, floating-point operations) of one update round: the best of 20 calls, and
    XLA's count of the compiled round's operations (its cost analysis)."""
    trainer = make_trainer(cfg)
    state = jax.block_until_ready(jax.jit(trainer.init)(jax.random.key(0)))
    update = jax.jit(lambda state: trainer.update(state)[0].replace(buffer=()))
    cost = update.lower(state).compile().cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost  # a list of one per device in older jaxlibs
    return best_time(update, state, repeats=20), float(cost["flops"])


# One update round with CDC's parts removed in turn: what each costs is the difference. All
# of them at N = BREAKDOWN_AGENTS; at N = 10 (whose compiles take minutes) CDC's and the
# uniform weights' only, which the share needs.
BREAKDOWN_AGENTS = 4
ROUND_VARIANTS = {
    "CDC": {},
    "CDC, uniform weights": {"aggregation": "mean"},  # no heat kernel, and no phi_s (its edges unused)
    "CDC, no communication": {"aggregation": "none"},  # no pair networks either: phi_pi and the LSTM critic
    "CDC, MLP critic": {"cdc_critic": "mlp"},  # MADDPG's critics in place of the LSTM
    "MADDPG": {},
}


def work_table(work: dict) -> list[str]:
    """Where CDC's round goes, in operations (XLA's count) and time, and the floor that the
    operations alone put under one thesis-schedule run at the rate this machine reached."""
    lines = [
        "",
        "## Where the update round's time goes",
        "",
        "XLA's count of floating-point operations in one compiled update round (its cost analysis), the round's time"
        " (best of 20), and the rate the two give.",
        "",
        "| agents | round | GFLOP | ms | GFLOP/s |",
        "|---:|---|---:|---:|---:|",
    ]
    for (n, variant), (seconds, flops) in work.items():
        lines.append(f"| {n} | {variant} | {flops / 1e9:.2f} | {seconds * 1e3:,.1f} | {flops / 1e9 / seconds:.1f} |")
    seconds, flops = work[BREAKDOWN_AGENTS, "CDC"]
    lines += [
        "",
        f"A thesis-schedule run on Formation with {BREAKDOWN_AGENTS} agents has {THESIS_ROUNDS:,} update rounds:"
        f" {THESIS_ROUNDS * flops / 1e12:.0f} TFLOP, {THESIS_ROUNDS * seconds / 60:.1f} minutes at the {flops / 1e9 / seconds:.1f} GFLOP/s measured above, before"
        " collection and evaluation.",
    ]
    return lines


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
        f" period of {args.frames:,} frames after the warm-up, compilation excluded, best of 2 consecutive periods (the state donated, as in a run).",
        "",
        "| agents | MADDPG (frames/s) | CDC (frames/s) | CDC / MADDPG | CDC update round (ms)"
        " | same round, uniform weights (ms) | heat kernel and phi_s's share |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]
    work = {}  # (n, variant) -> (seconds, flops) of one update round
    for n in (4, 10):
        maddpg = frames_per_second(config("maddpg", n, args.frames))
        cdc = frames_per_second(config("cdc", n, args.frames))
        for variant, changes in ROUND_VARIANTS.items():
            if n != BREAKDOWN_AGENTS and variant not in ("CDC", "CDC, uniform weights"):
                continue
            algo = "maddpg" if variant == "MADDPG" else "cdc"
            work[n, variant] = update_round(config(algo, n, args.frames, **changes))
        with_kernel, uniform = work[n, "CDC"][0], work[n, "CDC, uniform weights"][0]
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
        f" take about {THESIS_FRAMES / rate_at_4 / 60:.0f} minutes here (extrapolated from the period above, not run;"
        f" `--full-run` runs it), against the target of 10 minutes; the heat kernel with the edge network phi_s is"
        f" {share_at_4:.0%} of an update round.",
    ]
    lines += work_table(work)
    lines += ["", "## The heat kernel's routes", ""]
    with jax.enable_x64(False):
        lines += grid_table(4)
    if args.full_run:
        cfg = TrainConfig(
            env="formation_control",
            algo="cdc",
            n_agents=4,
            total_steps=THESIS_FRAMES,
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
            f"CDC on Formation Control with 4 agents, 50,000 episodes of 50 steps ({cfg.total_steps:,} frames,"
            f" {(cfg.total_steps - cfg.learning_starts) // cfg.update_every:,} update rounds after a warm-up of"
            f" {cfg.learning_starts:,} frames), minibatches of 1,024, evaluated every 50,000 frames (10 episodes):"
            f" {seconds / 60:.1f} minutes, compilation included (target: under 10; the thesis: about 8.3 hours on a"
            f" GTX TITAN X). Last evaluation return: {float(metrics['eval_return'][-1]):.2f}.",
        ]
    lines += ["", f"Whole benchmark: {(time.perf_counter() - started) / 60:.1f} minutes."]
    write_results(args.out, lines)


if __name__ == "__main__":
    main()
