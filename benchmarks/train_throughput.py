"""Training throughput: marljax's MADDPG against BenchMARL's, side by side in one run.

MADDPG on Cooperative Navigation with 3 agents and the thesis schedule: 10 parallel
environments collect 100 transitions, then one update round on a minibatch of 1,024
from a replay buffer of 10^6; actors and critics of two hidden layers (64, then 256
units); frames (collected transitions) per second of whole training, compilation
excluded.

- marljax: `make_trainer(...)`, one evaluation period jitted, timed after compiling
  (best of 2); discrete actions (the thesis's Gumbel-Softmax) and continuous ones.
- BenchMARL's MADDPG on VMAS `simple_spread` (torch, CPU) with the same schedule,
  batch, layer sizes (ReLU), independent actors and critics. BenchMARL's MADDPG has
  continuous actions only, so the like-for-like ratio is against marljax's continuous
  run. Its own training-loop timer (`Experiment.total_time`) is used, which leaves out
  its set-up; best of 2 runs, each in a process of its own (torch's OpenMP threads spin
  after work).

Also: seed scaling (1, 2, 4 and 8 vmapped seeds, 64 units, discrete), and the cost of
drawing a minibatch from the buffer as a share of an update round.
Writes benchmarks/results/train_throughput.md and quotes it in README.md.
"""

from __future__ import annotations

import argparse
import datetime
import functools
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp

from marljax.config import TrainConfig
from marljax.train import make_trainer

sys.path.insert(0, str(Path(__file__).parent))
from common import best_time, machine, quote_in_readme, versions, write_results  # noqa: E402

DEFAULT_OUT = Path(__file__).parent / "results" / "train_throughput.md"
WARMUP = 1_100  # the first multiple of 100 above the batch size


def config(hidden: int, continuous: bool, frames: int) -> TrainConfig:
    return TrainConfig(
        env="cn",
        n_agents=3,
        continuous=continuous,
        total_steps=WARMUP + frames,
        learning_starts=WARMUP,
        eval_every=frames,
        eval_episodes=10,
        n_envs=10,
        update_every=100,
        batch_size=1024,
        buffer_size=1_000_000,
        actor_hidden=(hidden, hidden),
        critic_hidden=(hidden, hidden),
    )


def marljax_seconds(cfg: TrainConfig, seeds: int = 1, repeats: int = 2) -> float:
    """Best wall time of the training period (all but the warm-up), after compiling it."""
    trainer = make_trainer(cfg)
    keys = jax.vmap(jax.random.key)(jnp.arange(seeds))
    state = jax.block_until_ready(jax.jit(jax.vmap(trainer.init))(keys))
    advance = jax.jit(jax.vmap(functools.partial(trainer.advance, n_periods=1))).lower(state).compile()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(advance(state))
        times.append(time.perf_counter() - start)
    return min(times)


def sampling_share(cfg: TrainConfig) -> tuple[float, float]:
    """(seconds to draw one minibatch, seconds of one whole update round), each the best of
    many calls, on a buffer holding the warm-up transitions."""
    trainer = make_trainer(cfg)
    state = jax.block_until_ready(jax.jit(trainer.init)(jax.random.key(0)))
    sample = jax.jit(lambda s, k: trainer.buffer.sample(s.buffer, k).experience)

    @jax.jit
    def update(state):
        # Everything an update round produces but the untouched buffer, which a
        # standalone call would otherwise copy whole (inside training it is carried).
        new, metrics = trainer.update(state)
        return new.replace(buffer=(), env_state=()), metrics

    key = jax.random.key(1)
    return best_time(sample, state, key), best_time(update, state)


def benchmarl_fps(hidden: int, frames: int) -> float:
    """BenchMARL's MADDPG on VMAS simple_spread, 3 agents, the same schedule (run in a worker)."""
    import torch
    from benchmarl.algorithms import MaddpgConfig
    from benchmarl.environments import VmasTask
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    experiment = ExperimentConfig.get_from_yaml()
    experiment.sampling_device = experiment.train_device = experiment.buffer_device = "cpu"
    experiment.share_policy_params = False
    experiment.gamma, experiment.lr, experiment.clip_grad_val, experiment.polyak_tau = 0.95, 1e-3, 0.5, 0.01
    experiment.off_policy_collected_frames_per_batch = 100
    experiment.off_policy_n_envs_per_worker = 10
    experiment.off_policy_n_optimizer_steps = 1
    experiment.off_policy_train_batch_size = 1024
    experiment.off_policy_memory_size = 1_000_000
    experiment.off_policy_init_random_frames = 0
    experiment.max_n_frames = frames
    experiment.evaluation = experiment.render = experiment.create_json = False
    experiment.loggers = []
    experiment.checkpoint_interval, experiment.checkpoint_at_end = 0, False
    experiment.save_folder = tempfile.mkdtemp()
    task = VmasTask.SIMPLE_SPREAD.get_from_yaml()
    task.config.update(max_steps=100, n_agents=3)
    algorithm = MaddpgConfig.get_from_yaml()
    algorithm.share_param_critic = False
    model = MlpConfig(num_cells=[hidden, hidden], layer_class=torch.nn.Linear, activation_class=torch.nn.ReLU)
    run = Experiment(
        task=task, algorithm_config=algorithm, model_config=model, critic_model_config=model, seed=0, config=experiment
    )
    run.run()
    return run.total_frames / run.total_time


def benchmarl_in_worker(hidden: int, frames: int) -> float:
    command = [sys.executable, __file__, "--benchmarl-worker", str(hidden), str(frames)]
    return float(subprocess.run(command, capture_output=True, text=True, check=True).stdout.split()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=100_000, help="training frames per marljax measurement")
    parser.add_argument("--benchmarl-frames", type=int, default=20_000, help="frames per BenchMARL measurement")
    parser.add_argument("--scaling-frames", type=int, default=50_000, help="frames per seed in the seed-scaling runs")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--benchmarl-worker", type=int, nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.benchmarl_worker:
        print(benchmarl_fps(*args.benchmarl_worker))
        return
    for name in ("frames", "benchmarl_frames", "scaling_frames"):
        if getattr(args, name) < 100 or getattr(args, name) % 100:
            parser.error(f"--{name.replace('_', '-')} must be a positive multiple of 100")

    rows = []
    for hidden in (64, 256):
        discrete = args.frames / marljax_seconds(config(hidden, False, args.frames))
        continuous = args.frames / marljax_seconds(config(hidden, True, args.frames))
        peer = max(benchmarl_in_worker(hidden, args.benchmarl_frames) for _ in range(2))
        rows.append((hidden, discrete, continuous, peer))
        print(f"{hidden} units: marljax {discrete:,.0f} discrete, {continuous:,.0f} continuous; BenchMARL {peer:,.0f}")

    scaling = []
    for seeds in (1, 2, 4, 8):
        seconds = marljax_seconds(config(64, False, args.scaling_frames), seeds, repeats=1)
        scaling.append((seeds, seconds))
        print(f"{seeds} seeds: {seconds:.2f} s", flush=True)
    one = scaling[0][1]

    sample_s, update_s = sampling_share(config(64, False, args.frames))
    results = [
        "| hidden units | marljax discrete | marljax continuous | BenchMARL (continuous) | continuous / BenchMARL"
        " | discrete / BenchMARL |",
        "|---:|---:|---:|---:|---:|---:|",
        *(f"| {h} | {d:,.0f} | {c:,.0f} | {p:,.0f} | {c / p:.1f}x | {d / p:.1f}x |" for h, d, c, p in rows),
        "",
        f"Seed scaling: {args.scaling_frames:,} frames per seed, 64 units, discrete, seeds vmapped in one program.",
        "",
        "| seeds | seconds | seconds per seed | cost / one seed |",
        "|---:|---:|---:|---:|",
        *(f"| {s} | {t:.2f} | {t / s:.2f} | {t / one:.2f}x |" for s, t in scaling),
        "",
        f"Drawing a minibatch of 1,024 from the buffer (flashbax): {sample_s * 1e3:.3f} ms, {100 * sample_s / update_s:.1f}%"
        f" of an update round ({update_s * 1e3:.2f} ms, which includes the draw); best of 50 calls.",
    ]
    lines = [
        "# Training throughput: MADDPG on Cooperative Navigation, 3 agents",
        "",
        f"Measured {datetime.date.today().isoformat()} on {machine()}.",
        f"Versions: {versions()}.",
        "Thesis schedule: 10 environments collect 100 transitions, then one update round on a minibatch of 1,024 from a"
        " buffer of 10^6; two hidden layers per actor and critic. Frames (transitions collected) per second of whole"
        f" training (collection, replay, updates, evaluation), compilation excluded, best of 2: marljax over"
        f" {args.frames:,} frames after a {WARMUP:,}-frame warm-up, BenchMARL over {args.benchmarl_frames:,} frames by"
        " its own training-loop timer, in processes of their own, right after. BenchMARL's MADDPG has continuous"
        " actions only: the like-for-like ratio is marljax continuous / BenchMARL; marljax discrete is the thesis"
        " setting (Gumbel-Softmax).",
        "",
        *results,
    ]
    write_results(args.out, lines)
    if args.out == DEFAULT_OUT:
        quote_in_readme("train-throughput", results)


if __name__ == "__main__":
    main()
