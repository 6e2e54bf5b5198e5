"""Training throughput: marljax's MADDPG against BenchMARL's, at two schedules, side by side in one run.

MADDPG on Cooperative Navigation with 3 agents: minibatches of 1,024 from a replay buffer
of 10^6, one update round per 100 collected frames, actors and critics of two hidden layers
(64, then 256 units); frames (collected transitions) per second of whole training,
compilation excluded. Two schedules of that same update-to-data ratio:

- thesis: 10 environments collect 100 frames, then one update round;
- chunked: 60 environments collect 6,000 frames, then 60 update rounds back to back
  (marljax's `updates_per_round=60`), where BenchMARL's per-iteration overhead is spread
  over 60 times the work.

- marljax: `common.period_seconds`, one evaluation period jitted, timed after compiling
  (best of 2 consecutive periods, the state donated as a run donates it); discrete actions (the thesis's Gumbel-Softmax) and continuous ones.
- BenchMARL's MADDPG on VMAS `simple_spread` (torch, CPU, the environments of a
  collection batched in one VMAS environment, torch threads = cores), each schedule set
  through BenchMARL's own off-policy fields, with the same batch, buffer, layer sizes
  (ReLU), independent actors and critics, gamma, tau, clip norm and Adam epsilon.
  BenchMARL's MADDPG has continuous actions only, so the like-for-like ratio is against
  marljax's continuous run. Its own training-loop timer (`Experiment.total_time`) is
  used, which leaves out its set-up; best of 2 runs, each in a process of its own
  (torch's OpenMP threads spin after work).

The headline is the ratio against BenchMARL at its faster schedule. Also: a profile of a
marljax round (one collection and its update rounds; each part its own jitted function on
the same state), seed scaling (1, 2, 4 and 8 vmapped seeds, thesis schedule, 64 units,
discrete), and the cost of drawing a minibatch as a share of an update round.
Writes benchmarks/results/train_throughput.md and quotes it in README.md; with --out
elsewhere (e.g. a quick run with small frame counts), only that file.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import functools
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax

from marljax.config import TrainConfig
from marljax.train import make_trainer

sys.path.insert(0, str(Path(__file__).parent))
from common import best_time, machine, period_seconds, quote_in_readme, versions, write_results  # noqa: E402

DEFAULT_OUT = Path(__file__).parent / "results" / "train_throughput.md"
UPDATE_EVERY = 100  # frames per update round in both schedules: the thesis's update-to-data ratio
BATCH = 1024
BUFFER = 1_000_000
HIDDEN = (64, 256)
EVAL_EPISODES = 10  # the one evaluation in marljax's measured period


@dataclasses.dataclass(frozen=True)
class Schedule:
    name: str
    n_envs: int
    updates_per_round: int  # update rounds after each collection of updates_per_round x UPDATE_EVERY frames

    @property
    def collection(self) -> int:
        return self.updates_per_round * UPDATE_EVERY

    @property
    def warmup(self) -> int:
        """marljax's warm-up: the fewest whole collections that hold a minibatch."""
        return -(-BATCH // self.collection) * self.collection

    def describe(self) -> str:
        rounds = "one update round" if self.updates_per_round == 1 else f"{self.updates_per_round} update rounds"
        return f"{self.n_envs} environments collect {self.collection:,} frames, then {rounds}"


SCHEDULES = {schedule.name: schedule for schedule in (Schedule("thesis", 10, 1), Schedule("chunked", 60, 60))}
WHOLE = max(schedule.collection for schedule in SCHEDULES.values())  # frame counts: whole collections of both


def config(schedule: Schedule, hidden: int, continuous: bool, frames: int) -> TrainConfig:
    return TrainConfig(
        env="cn",
        n_agents=3,
        continuous=continuous,
        total_steps=schedule.warmup + frames,
        learning_starts=schedule.warmup,
        eval_every=frames,
        eval_episodes=EVAL_EPISODES,
        n_envs=schedule.n_envs,
        update_every=UPDATE_EVERY,
        updates_per_round=schedule.updates_per_round,
        batch_size=BATCH,
        buffer_size=BUFFER,
        actor_hidden=(hidden, hidden),
        critic_hidden=(hidden, hidden),
    )


PARTS = ("collection", "buffer draws", "critic updates", "actor updates", "target updates", "evaluation")


def profile(cfg: TrainConfig) -> dict[str, float]:
    """Seconds per round (one collection and its update rounds) of each of PARTS, each its own
    jitted function on the state after the warm-up, best of 50 calls; evaluation amortised
    over its period. Also "update round": one whole `update`, the draw included."""
    trainer = make_trainer(cfg)
    state = jax.block_until_ready(jax.jit(trainer.init)(jax.random.key(0)))
    key = jax.random.key(1)

    def without_buffer(state):  # a standalone call would otherwise copy the untouched buffer (training carries it)
        return state.replace(buffer=())

    sample = jax.jit(lambda state, key: trainer.buffer.sample(state.buffer, key).experience)
    critic = jax.jit(lambda state, batch, key: without_buffer(trainer.update_critic(state, trainer.replay(batch), key)[0]))
    actor = jax.jit(lambda state, batch, key: without_buffer(trainer.update_actor(state, trainer.replay(batch), key)[0]))
    targets = jax.jit(lambda state: without_buffer(trainer.update_targets(state)))
    update = jax.jit(lambda state: without_buffer(trainer.update(state)[0]))
    evaluate = jax.jit(functools.partial(trainer.evaluate, n_episodes=cfg.eval_episodes))
    batch = sample(state, key)
    rounds = cfg.updates_per_round
    seconds = {
        "buffer draws": rounds * best_time(sample, state, key),
        "critic updates": rounds * best_time(critic, state, batch, key),
        "actor updates": rounds * best_time(actor, state, batch, key),
        "target updates": rounds * best_time(targets, state),
        "evaluation": best_time(evaluate, state.actor, key) * rounds * cfg.update_every / cfg.eval_every,
        "update round": best_time(update, state),
    }
    # Collection writes the buffer, so it runs on a donated state, each call on the last one's result.
    collect = jax.jit(lambda s: trainer.collect(s, trainer.derived.steps_per_collection)[0], donate_argnums=0)
    state = jax.block_until_ready(collect(state))
    times = []
    for _ in range(50):
        start = time.perf_counter()
        state = jax.block_until_ready(collect(state))
        times.append(time.perf_counter() - start)
    return {"collection": min(times), **seconds}


def benchmarl_fps(schedule: Schedule, hidden: int, frames: int) -> float:
    """BenchMARL's MADDPG on VMAS simple_spread, 3 agents, the same schedule (run in a worker)."""
    import torch
    from benchmarl.algorithms import MaddpgConfig
    from benchmarl.environments import VmasTask
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    torch.set_num_threads(os.cpu_count())
    experiment = ExperimentConfig.get_from_yaml()
    experiment.sampling_device = experiment.train_device = experiment.buffer_device = "cpu"
    experiment.share_policy_params = False
    experiment.gamma, experiment.lr, experiment.clip_grad_val, experiment.polyak_tau = 0.95, 1e-3, 0.5, 0.01
    experiment.adam_eps = 1e-8  # optax's default (BenchMARL's is 1e-6)
    experiment.off_policy_collected_frames_per_batch = schedule.collection
    experiment.off_policy_n_envs_per_worker = schedule.n_envs  # VMAS steps them as one batched environment
    experiment.off_policy_n_optimizer_steps = schedule.updates_per_round
    experiment.off_policy_train_batch_size = BATCH
    experiment.off_policy_memory_size = BUFFER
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


def benchmarl_in_worker(schedule: Schedule, hidden: int, frames: int) -> float:
    command = [sys.executable, __file__, "--benchmarl-worker", schedule.name, str(hidden), str(frames)]
    return float(subprocess.run(command, capture_output=True, text=True, check=True).stdout.split()[-1])


def profile_table(profiles: dict[tuple[str, int], dict[str, float]], measured: dict[tuple[str, int], float]) -> list[str]:
    """Milliseconds per round of each part, with its share of their sum, and the round as measured in training."""
    columns = list(profiles)
    total = {c: sum(profiles[c][part] for part in PARTS) for c in columns}

    def row(label: str, cell) -> str:
        return f"| {label} | " + " | ".join(cell(c) for c in columns) + " |"

    def share(part: str):
        return lambda c: f"{1e3 * profiles[c][part]:.2f} ms ({100 * profiles[c][part] / total[c]:.0f}%)"

    return [
        "| part of a round | " + " | ".join(f"{s}, {h} units" for s, h in columns) + " |",
        "|---|" + "---:|" * len(columns),
        *(row(part, share(part)) for part in PARTS),
        row("sum of the parts", lambda c: f"{1e3 * total[c]:.2f} ms"),
        row("round in training", lambda c: f"{1e3 * measured[c]:.2f} ms ({measured[c] / total[c]:.2f}x the sum)"),
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=60_000, help="training frames per marljax measurement")
    parser.add_argument("--benchmarl-frames", type=int, default=60_000, help="frames per BenchMARL measurement")
    parser.add_argument("--scaling-frames", type=int, default=50_000, help="frames per seed in the seed-scaling runs")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--benchmarl-worker", nargs=3, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.benchmarl_worker:
        name, hidden, frames = args.benchmarl_worker
        print(benchmarl_fps(SCHEDULES[name], int(hidden), int(frames)))
        return
    for name in ("frames", "benchmarl_frames"):
        if getattr(args, name) < WHOLE or getattr(args, name) % WHOLE:
            parser.error(f"--{name.replace('_', '-')} must be a positive multiple of {WHOLE:,} (whole collections)")
    if args.scaling_frames < UPDATE_EVERY or args.scaling_frames % UPDATE_EVERY:
        parser.error(f"--scaling-frames must be a positive multiple of {UPDATE_EVERY}")

    rows, profiles, measured = [], {}, {}
    for schedule in SCHEDULES.values():
        for hidden in HIDDEN:
            discrete = args.frames / period_seconds(config(schedule, hidden, False, args.frames))
            continuous = args.frames / period_seconds(config(schedule, hidden, True, args.frames))
            peer = max(benchmarl_in_worker(schedule, hidden, args.benchmarl_frames) for _ in range(2))
            profiles[schedule.name, hidden] = profile(config(schedule, hidden, True, args.frames))
            measured[schedule.name, hidden] = schedule.collection / continuous
            rows.append((schedule.name, hidden, discrete, continuous, peer))
            print(
                f"{schedule.name}, {hidden} units: marljax {discrete:,.0f} discrete, {continuous:,.0f} continuous;"
                f" BenchMARL {peer:,.0f}",
                flush=True,
            )

    headline = []
    for hidden in HIDDEN:
        by_schedule = {s: (d, c, p) for s, h, d, c, p in rows if h == hidden}
        peer_best = max(by_schedule, key=lambda s: by_schedule[s][2])
        ours_best = max(by_schedule, key=lambda s: by_schedule[s][1])
        peer_fps = by_schedule[peer_best][2]
        headline.append(
            f"- {hidden} units: BenchMARL is faster at the {peer_best} schedule ({peer_fps:,.0f} frames/s); marljax"
            f" continuous on that schedule {by_schedule[peer_best][1] / peer_fps:.1f}x, at its own faster"
            f" ({ours_best}) {by_schedule[ours_best][1] / peer_fps:.1f}x."
        )

    scaling = []
    for seeds in (1, 2, 4, 8):
        seconds = period_seconds(config(SCHEDULES["thesis"], 64, False, args.scaling_frames), seeds, repeats=1)
        scaling.append((seeds, seconds))
        print(f"{seeds} seeds: {seconds:.2f} s", flush=True)
    one = scaling[0][1]

    thesis_64 = profiles["thesis", 64]
    draw_s, update_s = thesis_64["buffer draws"], thesis_64["update round"]
    results = [
        "| schedule | hidden units | marljax discrete | marljax continuous | BenchMARL (continuous)"
        " | continuous / BenchMARL | discrete / BenchMARL |",
        "|---|---:|---:|---:|---:|---:|---:|",
        *(f"| {s} | {h} | {d:,.0f} | {c:,.0f} | {p:,.0f} | {c / p:.1f}x | {d / p:.1f}x |" for s, h, d, c, p in rows),
        "",
        "Against BenchMARL at its faster schedule (the headline; like for like is marljax continuous on the same schedule):",
        "",
        *headline,
        "",
        "Where a marljax round goes (one collection and its update rounds; continuous; each part its own jitted"
        " function on the state after the warm-up, best of 50 calls; per-update parts times the rounds per"
        f" collection; evaluation of {EVAL_EPISODES} episodes"
        f" amortised over its period of {args.frames:,} frames); shares are of the sum of the parts. The round as"
        " measured in training (from the continuous throughput above) differs from that sum by what the loop"
        " adds or saves, not broken down further here.",
        "",
        *profile_table(profiles, measured),
        "",
        f"Seed scaling: {args.scaling_frames:,} frames per seed, thesis schedule, 64 units, discrete, seeds vmapped"
        " in one program.",
        "",
        "| seeds | seconds | seconds per seed | cost / one seed |",
        "|---:|---:|---:|---:|",
        *(f"| {s} | {t:.2f} | {t / s:.2f} | {t / one:.2f}x |" for s, t in scaling),
        "",
        f"Drawing a minibatch of 1,024 from the buffer (flashbax): {draw_s * 1e3:.3f} ms, {100 * draw_s / update_s:.1f}%"
        f" of an update round ({update_s * 1e3:.2f} ms, which includes the draw; thesis schedule, 64 units,"
        " continuous); best of 50 calls.",
    ]
    schedules = "; ".join(f"{s.name}: {s.describe()}" for s in SCHEDULES.values())
    lines = [
        "# Training throughput: MADDPG on Cooperative Navigation, 3 agents",
        "",
        f"Measured {datetime.date.today().isoformat()} on {machine()}.",
        f"Versions: {versions()}.",
        f"Schedules, both one update round per {UPDATE_EVERY} frames: {schedules}. Minibatches of {BATCH:,} from a"
        " buffer of 10^6; two hidden layers per actor and critic. Frames (transitions collected) per second of whole"
        " training (collection, replay, updates, evaluation), compilation excluded, best of 2 (marljax: consecutive periods, the state donated as in a run): marljax over"
        f" {args.frames:,} frames after a warm-up of the fewest whole collections that hold a minibatch, BenchMARL"
        f" over {args.benchmarl_frames:,} frames by its own training-loop timer, in processes of their own, right"
        " after. BenchMARL's MADDPG has continuous actions only: the like-for-like ratio is marljax continuous /"
        " BenchMARL; marljax discrete is the thesis setting (Gumbel-Softmax).",
        "",
        "BenchMARL is configured through its own fields at each schedule: `off_policy_collected_frames_per_batch`"
        " (100 or 6,000), `off_policy_n_envs_per_worker` (10 or 60: one batched VMAS environment),"
        f" `off_policy_n_optimizer_steps` (1 or 60), `off_policy_train_batch_size` {BATCH:,},"
        f" `off_policy_memory_size` 10^6, no random initial frames, on CPU with {os.cpu_count()} torch threads;"
        " independent actors and critics (`share_policy_params`, `share_param_critic` False) of the same layers"
        " (ReLU), gamma 0.95, tau 0.01, gradient norms clipped at 0.5, Adam epsilon 1e-8, its evaluation, loggers"
        " and checkpoints off. Remaining differences: BenchMARL has one learning rate (1e-3) for actors and"
        " critics, marljax 1e-4 and 1e-3; BenchMARL clips the norm over all agents' networks of one loss"
        " together, marljax per agent; its exploration is its MADDPG's default (additive Gaussian noise,"
        " annealed), marljax's Ornstein-Uhlenbeck noise; marljax's measured period includes one evaluation of"
        f" {EVAL_EPISODES} episodes, BenchMARL's none; VMAS `simple_spread` and marljax's `cn` are the same task"
        " in different code.",
        "",
        *results,
    ]
    write_results(args.out, lines)
    if args.out == DEFAULT_OUT:
        quote_in_readme("train-throughput", results)


if __name__ == "__main__":
    main()
