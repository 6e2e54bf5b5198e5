"""The command line: `marljax train`, `marljax eval RUN_DIR`, `marljax list`.

marljax train --env cn --algo maddpg --seeds 5 --total-steps 2000000
marljax train --env cn --algo maddpg --logger tensorboard wandb
marljax eval runs/cn_maddpg
marljax list
"""

from __future__ import annotations

import dataclasses
import signal
import sys
import time
from pathlib import Path
from typing import Annotated, Literal

import jax
import tyro
from absl import logging as absl_logging
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

import envs
from envs.core.environment import is_integer
from marljax import algorithms, report
from marljax.checkpoint import Checkpointer
from marljax.config import TrainConfig
from marljax.run import RunInterrupted, TrainingDiverged, check_name, load_config, run
from marljax.sweep import config_keys, config_seeds, evaluate_seeds
from marljax.train import make_trainer

console = Console()


@dataclasses.dataclass(frozen=True)
class Train:
    """Train a learner (a vmapped seed sweep), writing runs/<name>/: config, metrics log,
    checkpoints, learning curves and the evaluation table. Run again to resume."""

    config: Annotated[TrainConfig, tyro.conf.OmitArgPrefixes]
    name: str | None = None
    """Run folder name under runs_dir, one plain folder name (default: <env>_<algo>)."""
    runs_dir: Path = Path("runs")
    """Where run folders go."""
    overwrite: bool = False
    """Start afresh, deleting an existing run folder of this name."""
    distributed: bool = False
    """Call jax.distributed.initialize() first, to spread the seeds over several hosts."""
    logger: tuple[Literal["tensorboard", "wandb"], ...] = ()
    """Also write every period's metrics, per seed and their mean, against transitions collected:
    TensorBoard to <run>/tensorboard, Weights & Biases (offline) to <run>/wandb."""

    def __call__(self) -> None:
        if self.distributed:
            jax.distributed.initialize()
        config = self.config
        run_dir = self.runs_dir / check_name(f"{config.env}_{config.algo}" if self.name is None else self.name)
        devices = len(jax.devices())
        console.print(f"[bold]{config.algo}[/] on [bold]{config.env}[/], {config.seeds} seed(s), {devices} device(s): {run_dir}")
        columns = (TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[status]}"), TimeRemainingColumn())
        with Progress(*columns, console=console) as progress:
            task = progress.add_task("training", total=None, status="compiling")
            start = [time.perf_counter(), 0]

            def on_period(done: int, total: int, metrics: dict) -> None:
                if start[1] == 0:  # the first period includes compilation
                    start[:] = [time.perf_counter(), done]
                    rate = "..."
                else:
                    steps = (done - start[1]) * config.eval_every * config.seeds
                    rate = f"{steps / (time.perf_counter() - start[0]):,.0f}"
                reward = f"reward {metrics['eval_return'].mean():.2f} (eval), {metrics['train_return'].mean():.2f} (train)"
                status = f"{rate} steps/s  {reward}"
                progress.update(task, total=total, completed=done, status=status)

            run(config, run_dir, overwrite=self.overwrite, on_period=on_period, loggers=self.logger)
        console.print((run_dir / "eval.md").read_text())
        console.print(f"curves: {run_dir / 'curves.png'}")


@dataclasses.dataclass(frozen=True)
class Eval:
    """Evaluate a run's latest checkpoint: the thesis metrics over many episodes, per seed."""

    run_dir: tyro.conf.Positional[Path]
    """A run folder written by `marljax train`."""
    episodes: int | None = None
    """Episodes per seed (default: the run's final_eval_episodes); another count writes
    eval_episodes_<N>.{json,md}, leaving the training's own evaluation as it is."""
    message_noise: float = 0.0
    """Standard deviation of Gaussian noise added to the agents' messages (MD-MADDPG's memory,
    section 3.6.2); the results go to eval_message_noise_<std>.{json,md}."""

    n_agents: int | None = None
    """Run the trained actors with this many agents (algorithms whose parameters are independent
    of the number of agents, in an environment whose observations do not grow with it); the
    results go to eval_n_agents_<N>.{json,md}."""

    step: int | None = None
    """The checkpoint to evaluate, by its number of evaluation periods (default: the latest);
    another writes eval_step_<S>.{json,md}."""

    def __call__(self) -> None:
        if not (self.run_dir / "config.json").exists():
            raise ValueError(f"{self.run_dir} is not a run folder (no config.json)")
        config = load_config(self.run_dir)
        if self.episodes is not None and (not is_integer(self.episodes) or self.episodes < 1):
            raise ValueError(f"--episodes must be an integer >= 1 (episodes per seed), got {self.episodes!r}")
        other_count = self.episodes is not None and self.episodes != config.final_eval_episodes
        if other_count:
            config = config.replace(final_eval_episodes=self.episodes)
        trainer = make_trainer(config)
        env = None if self.n_agents is None else config.replace(n_agents=self.n_agents).make_env()
        trainer.greedy_policy(None, self.message_noise, env)  # refuses what cannot run, before reading anything
        like = jax.eval_shape(jax.vmap(trainer.init_actor), config_keys(config))
        checkpointer = Checkpointer(self.run_dir / "checkpoints")
        try:
            latest = checkpointer.latest_step()
            actors, step = checkpointer.restore_actors(like, self.step)
        finally:
            checkpointer.close()
        per_episode = evaluate_seeds(trainer, actors, message_noise=self.message_noise, env=env)
        env = trainer.env if env is None else env
        summary = report.summarise(env, per_episode)
        seeds = config_seeds(config)
        name = "eval"
        if other_count:
            name += f"_episodes_{self.episodes}"
        if self.message_noise:
            name += f"_message_noise_{self.message_noise:g}"
        if self.n_agents is not None:
            name += f"_n_agents_{self.n_agents}"
        if step != latest:
            name += f"_step_{step}"
        report.write_evaluation(self.run_dir, env, config.algo, summary, config.final_eval_episodes, seeds, name)
        console.print(f"checkpoint after {step} of {trainer.derived.n_periods} evaluation periods")
        console.print(report.table(env, config.algo, summary))


@dataclasses.dataclass(frozen=True)
class List:
    """List the environments and the algorithms."""

    def __call__(self) -> None:
        table = Table(title="environments")
        for column in ("name", "agents", "obs", "actions", "metrics"):
            table.add_column(column)
        for name in envs.names():
            env = envs.make(name)
            kinds = {"discrete": "5 discrete", "continuous": "2-D continuous"}
            actions = " or ".join(kinds[kind] for kind in env.action_kinds)
            table.add_row(name, str(env.n_agents), str(env.obs_dim), actions, ", ".join(env.metrics))
        console.print(table)
        table = Table(title="algorithms")
        for column in ("name", "what", "any number of agents (default settings)"):
            table.add_column(column)
        default = TrainConfig()
        for algorithm in algorithms.ALGORITHMS.values():
            config = default.replace(algo=algorithm.name)
            free = algorithm.agent_count_free(config, config.settings())
            table.add_row(algorithm.name, algorithm.summary, "yes" if free else "no")
        console.print(table)


def main(args: list[str] | None = None) -> None:
    absl_logging.set_verbosity(absl_logging.ERROR)  # orbax's notes on asynchronous saves
    command = tyro.extras.subcommand_cli_from_dict({"train": Train, "eval": Eval, "list": List}, args=args)
    try:
        command()
    except ValueError as error:  # bad input: said before anything compiles
        raise SystemExit(f"error: {error}") from None
    except TrainingDiverged as error:
        raise SystemExit(f"error: {error}") from None
    except (RunInterrupted, KeyboardInterrupt) as error:  # Ctrl-C or SIGTERM: the run says where it stopped
        print(f"\n{error or 'stopped by Ctrl-C'}", file=sys.stderr)
        raise SystemExit(128 + getattr(error, "signal", signal.SIGINT)) from None  # the shell's 130 or 143


if __name__ == "__main__":
    main()
