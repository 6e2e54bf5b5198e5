"""A training run on disk: chunks of the jitted program, logs, checkpoints, results.

    runs/<name>/config.json       the config (a resumed run must match it)
    runs/<name>/metrics.jsonl     one line per evaluation period, every seed's values
    runs/<name>/checkpoints/      the whole train state after each period (orbax)
    runs/<name>/curves.png        reward against training episodes, mean and band over seeds
    runs/<name>/eval.json, eval.md  the final evaluation, in the layout of table 3.1
    runs/<name>/episode.gif       an episode of the first seed's greedy policy
    runs/<name>/tensorboard/, wandb/  with `loggers`: every period as it goes (loggers.py)

Seeds run as one vmapped program, their axis sharded over the devices. Each chunk is
one evaluation period, jitted once with the state donated; after each the metrics are
checked (a NaN stops the run, naming the period and the seeds, before anything is
saved, so the last good checkpoint stays) and a checkpoint is written. A run started
again with the same config resumes from its latest checkpoint and ends exactly as an
uninterrupted one (tested with SIGKILL).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import shutil
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import jax
import numpy as np

import envs
from marljax import report
from marljax.checkpoint import Checkpointer
from marljax.config import TrainConfig
from marljax.loggers import check_loggers, open_loggers
from marljax.sweep import seed_keys, seed_sharding
from marljax.train import Trainer, make_trainer


class TrainingDiverged(RuntimeError):
    """A loss or a parameter became NaN or infinite."""


@dataclasses.dataclass
class RunResult:
    run_dir: Path
    state: Any  # the final train state, a leading seed axis on every leaf
    history: list[dict]  # metrics.jsonl, one dict per period
    summary: dict  # the final evaluation (report.summarise)


def config_to_json(config: TrainConfig) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(config)))


def config_from_json(record: dict) -> TrainConfig:
    fields = {f.name: f for f in dataclasses.fields(TrainConfig)}
    unknown = set(record) - set(fields)
    if unknown:
        raise ValueError(f"config.json has fields this version does not know: {', '.join(sorted(unknown))}")
    return TrainConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in record.items()})


def load_config(run_dir: Path) -> TrainConfig:
    path = Path(run_dir) / "config.json"
    try:
        return config_from_json(json.loads(path.read_text()))
    except (OSError, json.JSONDecodeError, TypeError) as error:
        raise ValueError(f"cannot read the run's config at {path}: {error}") from error


def _prepare_dir(run_dir: Path, config: TrainConfig, overwrite: bool) -> None:
    if overwrite and run_dir.exists():
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir / "config.json"
    if path.exists():
        previous = load_config(run_dir)
        if previous != config:
            differ = [f.name for f in dataclasses.fields(TrainConfig) if getattr(previous, f.name) != getattr(config, f.name)]
            raise ValueError(
                f"{run_dir} holds a run with another config (differs in: {', '.join(differ)});"
                " choose another name, or overwrite it"
            )
    else:
        path.write_text(json.dumps(config_to_json(config), indent=2) + "\n")


def _compiled(trainer: Trainer, n_seeds: int) -> tuple[Callable, Callable, Callable]:
    """init, one-period advance and final evaluation, vmapped over seeds and jitted."""
    sharding = seed_sharding(n_seeds)
    init = jax.jit(jax.vmap(trainer.init), out_shardings=sharding)
    advance = jax.jit(jax.vmap(functools.partial(trainer.advance, n_periods=1)), donate_argnums=0)
    n_episodes = trainer.config.final_eval_episodes
    evaluate = jax.jit(jax.vmap(lambda state, key: trainer.evaluate(state.actor, key, n_episodes)))
    return init, advance, evaluate


def run(
    config: TrainConfig,
    run_dir: str | Path,
    overwrite: bool = False,
    on_period: Callable[[int, int, dict], None] | None = None,
    stop_after: int | None = None,
    loggers: Sequence[str] = (),
) -> RunResult:
    """Trains (or resumes) the run in `run_dir`, then evaluates it. `on_period(done, total,
    metrics)` reports progress; `stop_after` ends early after that many periods (tests);
    `loggers` ("tensorboard", "wandb") also write every period, as it goes (loggers.py)."""
    trainer = make_trainer(config)  # every check before anything compiles
    check_loggers(loggers)
    run_dir = Path(run_dir)
    _prepare_dir(run_dir, config, overwrite)
    init, advance, evaluate = _compiled(trainer, config.seeds)
    keys = jax.device_put(seed_keys(config.seed, config.seeds), seed_sharding(config.seeds))
    checkpointer = Checkpointer(run_dir / "checkpoints")
    state = init(keys)
    done = 0
    if checkpointer.latest_step() is not None:
        state, done = checkpointer.restore(state)
    history = _read_history(run_dir, done)
    total = trainer.derived.n_periods
    seeds = list(range(config.seed, config.seed + config.seeds))
    logger = open_loggers(loggers, run_dir, config, history)
    try:
        while done < total and (stop_after is None or done < stop_after):
            state, metrics = advance(state)
            metrics = {name: np.asarray(value)[:, 0] for name, value in jax.device_get(metrics).items()}
            if not metrics["finite"].all():
                bad = [seed for seed, ok in zip(seeds, metrics["finite"]) if not ok]
                raise TrainingDiverged(
                    f"NaN or inf in losses or parameters during evaluation period {done + 1} of {total}"
                    f" (update rounds up to {int(np.max(np.asarray(state.updates)))}), seeds {bad};"
                    f" the last good checkpoint ({done} periods) is kept in {checkpointer.directory}"
                )
            done += 1
            record = {"period": done, **{name: value.tolist() for name, value in metrics.items()}}
            history.append(record)
            with open(run_dir / "metrics.jsonl", "a") as log:
                log.write(json.dumps(record) + "\n")
            logger.write(record)
            checkpointer.save(done, state)
            if on_period is not None:
                on_period(done, total, metrics)
    finally:
        logger.close()
    checkpointer.close()
    summary = {}
    if done == total:
        eval_keys = jax.vmap(lambda k: jax.random.fold_in(k, 1))(keys)
        per_episode = jax.device_get(evaluate(state, eval_keys))
        summary = report.summarise(trainer.env, per_episode)
        report.write_evaluation(run_dir, trainer.env, config.algo, summary, config.final_eval_episodes, seeds)
        _plot(run_dir, config, history)
        first_seed = jax.tree.map(lambda x: x[0], state.actor)
        episode = envs.record_episode(trainer.env, jax.random.key(config.seed), trainer.greedy_policy(first_seed))
        envs.save_gif(trainer.env, episode, run_dir / "episode.gif")
    return RunResult(run_dir, state, history, summary)


def _read_history(run_dir: Path, done: int) -> list[dict]:
    """The logged periods up to the restored checkpoint; later lines are dropped (their
    periods run again) and the file rewritten to match."""
    path = run_dir / "metrics.jsonl"
    if not path.exists():
        return []
    history = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    history = [record for record in history if record["period"] <= done]
    path.write_text("".join(json.dumps(record) + "\n" for record in history))
    return history


def _plot(run_dir: Path, config: TrainConfig, history: list[dict]) -> None:
    episodes = np.array([np.mean(record["episodes"]) for record in history])
    returns = np.array([record["eval_return"] for record in history]).T  # [seeds, periods]
    train_returns = np.array([record["train_return"] for record in history]).T
    title = f"{config.algo} on {config.env} ({config.seeds} seed{'s' if config.seeds > 1 else ''})"
    report.plot_curves(run_dir / "curves.png", episodes, returns, title, train_returns)
