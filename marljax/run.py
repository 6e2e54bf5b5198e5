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
saved, so the last good checkpoint stays) and a checkpoint is written. On an accelerator
orbax copies the state to host RAM and training goes on while it writes; on a CPU the
checkpoint is written before the next period (orbax's synchronous save), because the state
lives in host RAM already and, donated while orbax still reads it, would be copied whole
(measured: a 2 GB state's three periods peaked at 4.0 GiB resident and took 25.9 s,
against 2.2 GiB and 9.5 s when each write finished first, once, on the project's AMD EPYC
beside two training runs). A synchronous save still copies what it writes: a 1 GiB state of
random floats peaked at 2.2 to 2.7 GiB resident over two saves, and a training run on a CPU
needs about 3.6 times its buffers (`train.CPU_CHECKPOINT_FOOTPRINT`, which `run` checks).
A resumed run reads its checkpoint into the state's shapes (`jax.eval_shape`) rather
than beside a freshly built state, so resuming does not hold the buffers twice either.
A run started again with the same config resumes from its latest checkpoint and ends exactly as an
uninterrupted one (tested with SIGKILL and with Ctrl-C, which stops cleanly after
finishing the checkpoint being written; SIGTERM, a job scheduler's stop, does the same).
A run holds its folder (`flock` on `.lock`, dropped by the kernel when the process ends,
so a kill leaves no stale lock): a second run into the same folder is refused. A metrics line is written whole and flushed to disk
before its checkpoint; a cut last line (a kill mid-write) is dropped on resume.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import functools
import json
import os
import shutil
import signal
import threading
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import IO, Any

import jax
import numpy as np

import envs
from envs.core.environment import is_integer
from marljax import report
from marljax.checkpoint import Checkpointer
from marljax.config import TrainConfig
from marljax.loggers import check_loggers, open_loggers
from marljax.sweep import config_keys, config_seeds, evaluate_seeds, seed_sharding
from marljax.train import Trainer, check_memory, make_trainer


class TrainingDiverged(RuntimeError):
    """A loss or a parameter became NaN or infinite."""


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM stopped the run cleanly; its message says where and how to resume
    (`signal`: the one that stopped it)."""

    def __init__(self, message: str, signal_number: int = signal.SIGINT):
        super().__init__(message)
        self.signal = signal_number


class _Stopped(KeyboardInterrupt):
    """SIGTERM in the main thread, raised like Ctrl-C's KeyboardInterrupt so that a job
    scheduler's stop ends the run as cleanly (the checkpoint being written finished)."""


def _raise_stopped(signum, frame):
    raise _Stopped


@dataclasses.dataclass
class RunResult:
    run_dir: Path
    state: Any  # the final train state, a leading seed axis on every leaf
    history: list[dict]  # metrics.jsonl, one dict per period
    summary: dict  # the final evaluation (report.summarise)


def config_to_json(config: TrainConfig) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(config)))


def config_from_json(record: dict) -> TrainConfig:
    """A config.json record as a config; records of runs written before the algorithms' settings
    were grouped (flat `memory_size`, ...) read the same."""
    return TrainConfig.from_dict(record)


def load_config(run_dir: Path) -> TrainConfig:
    path = Path(run_dir) / "config.json"
    try:
        return config_from_json(json.loads(path.read_text()))
    except (OSError, json.JSONDecodeError, TypeError) as error:
        raise ValueError(f"cannot read the run's config at {path}: {error}") from error


def check_name(name: str) -> str:
    """A run name is one plain folder name, so that the run stays under runs_dir."""
    if not isinstance(name, str) or name in ("", ".", "..") or Path(name).name != name or "\0" in name:
        raise ValueError(f"name must be a single folder name under runs_dir (no '/', not '.' or '..'), got {name!r}")
    return name


def _hold(run_dir: Path) -> IO:
    """An exclusive lock on the run folder, held while the returned file is open; the kernel
    drops it when the process ends, however it ends."""
    handle = open(run_dir / ".lock", "a+")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.seek(0)
        owner = handle.read().strip() or "unknown"
        handle.close()
        raise ValueError(
            f"{run_dir} is in use by another run (process {owner}); wait for it to end, or choose another name"
        ) from None
    handle.truncate(0)
    handle.write(f"{os.getpid()}\n")
    handle.flush()
    return handle


def _prepare_dir(run_dir: Path, config: TrainConfig, overwrite: bool) -> IO | None:
    """Creates (or checks) the run folder and locks it; returns the lock's file."""
    try:
        for folder in (run_dir, *run_dir.parents):
            if folder.exists():
                if not folder.is_dir():
                    what = "the run folder" if folder == run_dir else "runs_dir (or a folder above it)"
                    raise ValueError(f"{folder} is a file, but {what} must be a folder; choose another name or runs_dir")
                break
        run_dir.mkdir(parents=True, exist_ok=True)
        lock = _hold(run_dir) if jax.process_index() == 0 else None  # several hosts: the first holds it
    except OSError as error:
        raise ValueError(f"cannot create or write the run folder {run_dir}: {error.strerror or error}") from None
    try:
        _write_config(run_dir, config, overwrite)
    except BaseException:
        if lock is not None:
            lock.close()
        raise
    return lock


def _write_config(run_dir: Path, config: TrainConfig, overwrite: bool) -> None:
    if overwrite:
        for entry in run_dir.iterdir():
            if entry.name != ".lock":
                shutil.rmtree(entry) if entry.is_dir() and not entry.is_symlink() else entry.unlink()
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
        try:
            report.write_atomically(path, json.dumps(config_to_json(config), indent=2) + "\n")
        except OSError as error:
            raise ValueError(f"cannot write {path}: {error.strerror or error}") from None


def _compiled(trainer: Trainer, n_seeds: int) -> tuple[Callable, Callable]:
    """init and one-period advance, vmapped over seeds and jitted."""
    init = jax.jit(jax.vmap(trainer.init), out_shardings=seed_sharding(n_seeds))
    advance = jax.jit(jax.vmap(functools.partial(trainer.advance, n_periods=1)), donate_argnums=0)
    return init, advance


def run(
    config: TrainConfig,
    run_dir: str | Path,
    overwrite: bool = False,
    on_period: Callable[[int, int, dict], None] | None = None,
    stop_after: int | None = None,
    loggers: Sequence[str] = (),
    finish: bool = True,
) -> RunResult:
    """Trains (or resumes) the run in `run_dir`, then evaluates it. `on_period(done, total,
    metrics)` reports progress; `stop_after` ends early after that many periods (tests);
    `loggers` ("tensorboard", "wandb") also write every period, as it goes (loggers.py).
    Without `finish`, the run ends with its last checkpoint: no evaluation, curves or GIF
    (the experiments' cells evaluate it their own way)."""
    trainer = make_trainer(config)  # every check before anything compiles
    check_memory(config, trainer.learner.buffer_bytes, checkpointed=True)
    check_loggers(loggers)
    run_dir = Path(run_dir)
    lock = _prepare_dir(run_dir, config, overwrite)
    checkpointer, logger, done, total = None, None, 0, trainer.derived.n_periods
    with _stop_on_sigterm():  # a scheduler's SIGTERM stops the run as Ctrl-C does
        try:
            init, advance = _compiled(trainer, config.seeds)
            keys = jax.device_put(config_keys(config), seed_sharding(config.seeds))
            write_behind = jax.devices()[0].platform != "cpu"  # see the module's docstring
            checkpointer = Checkpointer(run_dir / "checkpoints", write_behind=write_behind)
            if checkpointer.latest_step() is not None:
                state, done = checkpointer.restore(jax.eval_shape(init, keys))
            else:
                state = init(keys)
            history = read_history(run_dir, done)
            seeds = config_seeds(config)
            logger = open_loggers(loggers, run_dir, config, history)
            while done < total and (stop_after is None or done < stop_after):
                state, metrics = advance(state)
                metrics = {name: np.asarray(value)[:, 0] for name, value in jax.device_get(metrics).items()}
                if not metrics["finite"].all():
                    bad = [seed for seed, ok in zip(seeds, metrics["finite"]) if not ok]
                    kept = (
                        f"the last good checkpoint (after period {done}) is kept in {checkpointer.directory}"
                        if done
                        else "no checkpoint was written yet; change the settings (e.g. lower learning rates) and start"
                        " again with --overwrite or another name"
                    )
                    raise TrainingDiverged(
                        f"NaN or inf in losses or parameters during evaluation period {done + 1} of {total}"
                        f" (update rounds up to {int(np.max(np.asarray(state.updates)))}), seeds {bad}; {kept}"
                    )
                done += 1
                record = {"period": done, **{name: value.tolist() for name, value in metrics.items()}}
                history.append(record)
                with _deferred_interrupt():  # the log line and the checkpoint's start (on a CPU, its write), whole
                    _append_line(run_dir / "metrics.jsonl", record)
                    checkpointer.save(done, state)
                logger.write(record)
                if on_period is not None:
                    on_period(done, total, metrics)
            checkpointer.close()  # the last save is on disk before the results are written
            summary = {}
            if done == total and finish:
                per_episode = evaluate_seeds(trainer, state.actor)
                summary = report.summarise(trainer.env, per_episode)
                report.write_evaluation(run_dir, trainer.env, config.algo, summary, config.final_eval_episodes, seeds)
                _plot(run_dir, config, history)
                first_seed = jax.tree.map(lambda x: x[0], state.actor)
                episode = envs.record_episode(trainer.env, jax.random.key(config.seed), trainer.greedy_policy(first_seed))
                envs.save_gif(trainer.env, episode, run_dir / "episode.gif")
        except KeyboardInterrupt as error:
            by = signal.SIGTERM if isinstance(error, _Stopped) else signal.SIGINT
            saved = None
            if checkpointer is not None:
                checkpointer.wait()  # the checkpoint being written is finished
                saved = checkpointer.latest_step()
            if saved is None:
                where = "before the first evaluation period was saved; run the same command again to start it"
            elif saved == total:
                where = f"after all {total} evaluation periods (saved); run the same command again for the final evaluation"
            else:
                where = f"after evaluation period {saved} of {total} (saved in {checkpointer.directory / str(saved)});"
                where += " run the same command again, without --overwrite, to resume from there"
            raise RunInterrupted(f"stopped by {'SIGTERM' if by == signal.SIGTERM else 'Ctrl-C'} {where}", by) from None
        finally:
            if logger is not None:
                logger.close()
            if checkpointer is not None:
                checkpointer.close()
            if lock is not None:
                lock.close()
    return RunResult(run_dir, state, history, summary)


@contextlib.contextmanager
def _stop_on_sigterm() -> Iterator[None]:
    """SIGTERM during the block stops the run as Ctrl-C does (in the main thread, where
    Python handles signals; elsewhere, and for a caller that set its own handler, nothing changes)."""
    previous = signal.getsignal(signal.SIGTERM)
    if threading.current_thread() is not threading.main_thread() or previous is not signal.SIG_DFL:
        yield
        return
    signal.signal(signal.SIGTERM, _raise_stopped)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def _deferred_interrupt() -> Iterator[None]:
    """Ctrl-C (and SIGTERM, under `_stop_on_sigterm`) during the block takes effect when it
    ends (in the main thread, where Python handles signals)."""
    handled = [signal.SIGINT] if signal.getsignal(signal.SIGINT) is not None else []  # None: set outside Python
    handled += [signal.SIGTERM] if signal.getsignal(signal.SIGTERM) is _raise_stopped else []
    if threading.current_thread() is not threading.main_thread() or not handled:
        yield
        return
    previous = {s: signal.getsignal(s) for s in handled}
    pending = []
    for s in handled:
        signal.signal(s, lambda signum, frame: pending.append(signum))
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    if pending:
        raise _Stopped if signal.SIGTERM in pending else KeyboardInterrupt


def _append_line(path: Path, record: dict) -> None:
    """One line in one write, flushed to disk: a kill leaves at most a cut last line."""
    with open(path, "a") as log:
        log.write(json.dumps(record) + "\n")
        log.flush()
        os.fsync(log.fileno())


def read_history(run_dir: Path, done: int) -> list[dict]:
    """The logged periods up to the restored checkpoint; later lines are dropped (their
    periods run again) and the file rewritten to match. An unreadable last line is what a
    kill mid-write leaves, and is dropped; one before it is damage, refused. Each period's
    line is on disk before its checkpoint, so a log without every period up to the
    checkpoint's was damaged or removed, and is refused too."""
    path = run_dir / "metrics.jsonl"
    text = path.read_text() if path.exists() else ""
    lines = [(number, line) for number, line in enumerate(text.splitlines(), 1) if line.strip()]
    history = []
    for number, line in lines:
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            record = None
        if not (isinstance(record, dict) and is_integer(record.get("period"))):
            if number == lines[-1][0]:
                break
            raise ValueError(
                f"{path}, line {number}: not a metrics record ({line[:60]!r}); the log is damaged: repair that line,"
                " or start again with --overwrite"
            )
        history.append(record)
    history = [record for record in history if record["period"] <= done]
    periods = [record["period"] for record in history]
    if periods != list(range(1, done + 1)):
        raise ValueError(
            f"{path} does not hold periods 1 to {done} of the checkpoint (it holds {_spans(periods) or 'none'}): the"
            " learning curve cannot be rebuilt; restore the file, or start again with --overwrite"
        )
    report.write_atomically(path, "".join(json.dumps(record) + "\n" for record in history))
    return history


def _spans(periods: list[int]) -> str:
    """`[1, 2, 3, 5]` -> "1-3, 5"."""
    spans: list[list[int]] = []
    for period in periods:
        if spans and period == spans[-1][1] + 1:
            spans[-1][1] = period
        else:
            spans.append([period, period])
    return ", ".join(f"{a}-{b}" if a != b else f"{a}" for a, b in spans)


def _plot(run_dir: Path, config: TrainConfig, history: list[dict]) -> None:
    episodes = np.array([np.mean(record["episodes"]) for record in history])
    returns = np.array([record["eval_return"] for record in history]).T  # [seeds, periods]
    train_returns = np.array([record["train_return"] for record in history]).T
    title = f"{config.algo} on {config.env} ({config.seeds} seed{'s' if config.seeds > 1 else ''})"
    report.plot_curves(run_dir / "curves.png", episodes, returns, title, train_returns)
