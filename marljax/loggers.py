"""Loggers: a run's metrics in TensorBoard or Weights & Biases (offline), as it goes.

After each evaluation period, on the host (nothing here is in the jitted program), every
metric of metrics.jsonl (`eval_return`, `train_return`, `episodes`, `critic_loss`,
`actor_loss`, `q`) is written per seed, as `seed_<s>/<metric>`, and averaged over the
seeds, as `mean/<metric>`, at x = `steps`: the transitions each seed has collected,
warm-up included (the same for every seed).

metrics.jsonl is the source of truth: on resume run.py cuts it back to the restored
checkpoint. A logger, when it opens, first writes what its log lacks of it, then each new
period, so that after any stop (SIGKILL included) its log holds every period once, with
metrics.jsonl's values:

- TensorBoard, runs/<name>/tensorboard/: the writer opens with purge_step 0, so TensorBoard
  drops the points of earlier writers (the periods a kill made run again among them; its
  fast loader does the same when a step comes again), and metrics.jsonl is written again
  (a killed writer may not have written its last points: tensorboardX writes from a queue).
- Weights & Biases, runs/<name>/wandb/, offline (no account, no network): every session
  resumes the run id kept in runs/<name>/wandb/run_id, in a new offline-run folder, and logs
  only the periods beyond the last step of the earlier sessions' transaction logs
  (run-<id>.wandb), so that each step is in exactly one session and steps increase from one
  session to the next, for `wandb sync runs/<name>/wandb/offline-run-*`. A killed session
  keeps only what wandb had flushed (every 15 seconds): what it lost is logged by the next
  one; what it kept beyond the restored checkpoint stays, and the rerun computes the same
  values (resumes are bitwise reproducible on the same devices).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import struct
import time
import uuid
import zlib
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Protocol

import numpy as np

from marljax.config import TrainConfig
from marljax.sweep import config_seeds

NOT_METRICS = ("period", "steps", "finite")


class Logger(Protocol):
    def write(self, record: dict) -> None:
        """Logs one period, a line of metrics.jsonl: {"period": p, "steps": [...], metric: [per seed]}."""

    def close(self) -> None:
        """Writes everything out."""


def check_loggers(names: Sequence[str]) -> None:
    """Refuses unknown names and loggers whose package is not installed."""
    for name in names:
        if name not in LOGGERS:
            raise ValueError(f"unknown logger {name!r}; available: {', '.join(LOGGERS)}")
        package = LOGGERS[name].package
        if importlib.util.find_spec(package) is None:
            raise ValueError(f"the {name} logger needs {package}: pip install 'marljax[{name}]'")


def open_loggers(names: Sequence[str], run_dir: Path, config: TrainConfig, history: list[dict]) -> Logger:
    """The named loggers as one, each brought level with `history` (metrics.jsonl)."""
    check_loggers(names)
    loggers = Loggers([])
    try:
        for name in dict.fromkeys(names):
            loggers.loggers.append(LOGGERS[name](Path(run_dir), config, history))
    except BaseException:
        loggers.close()
        raise
    return loggers


class Loggers:
    """Several loggers as one."""

    def __init__(self, loggers: list[Logger]):
        self.loggers = loggers

    def write(self, record: dict) -> None:
        for logger in self.loggers:
            logger.write(record)

    def close(self) -> None:
        for logger in self.loggers:
            logger.close()


def scalars(record: dict, config: TrainConfig) -> dict[str, float]:
    """One period's scalars: `seed_<s>/<metric>` for every seed, and `mean/<metric>`."""
    seeds = config_seeds(config)
    values = {}
    for name, per_seed in record.items():
        if name not in NOT_METRICS:
            values.update({f"seed_{seed}/{name}": float(value) for seed, value in zip(seeds, per_seed)})
            values[f"mean/{name}"] = float(np.mean(per_seed))
    return values


def step(record: dict) -> int:
    """The x axis: transitions collected per seed."""
    return int(record["steps"][0])


class TensorBoardLogger:
    package = "tensorboardX"

    def __init__(self, run_dir: Path, config: TrainConfig, history: list[dict]):
        from tensorboardX import SummaryWriter

        self.config = config
        # tensorboardX names event files by the second: the suffix keeps writers opened within
        # one apart, in the order opened (TensorBoard reads them in the order of their names).
        suffix = f".{time.time_ns()}"
        directory = str(run_dir / "tensorboard")
        self.writer = SummaryWriter(directory, purge_step=0, flush_secs=10, filename_suffix=suffix)  # on disk within 10 s
        for record in history:
            self.write(record)

    def write(self, record: dict) -> None:
        for tag, value in scalars(record, self.config).items():
            self.writer.add_scalar(tag, value, step(record))

    def close(self) -> None:
        self.writer.close()


class WandbLogger:
    """Closing it ends wandb's service in this process (a later run starts another)."""

    package = "wandb"

    def __init__(self, run_dir: Path, config: TrainConfig, history: list[dict]):
        import wandb

        directory = run_dir / "wandb"
        directory.mkdir(parents=True, exist_ok=True)
        id_path = directory / "run_id"
        if not id_path.exists():
            id_path.write_text(uuid.uuid4().hex[:8] + "\n")
        run_id = id_path.read_text().strip()
        self.config = config
        self.last_step = max(wandb_logged_steps(directory, run_id), default=-1)
        self.run = wandb.init(
            mode="offline",
            dir=run_dir,
            id=run_id,
            resume="allow",
            project="marljax",
            name=run_dir.name,
            config=dataclasses.asdict(config),
            settings=wandb.Settings(silent=True, console="off"),
        )
        for record in history:
            self.write(record)

    def write(self, record: dict) -> None:
        if step(record) > self.last_step:
            self.run.log(scalars(record, self.config), step=step(record))
            self.last_step = step(record)

    def close(self) -> None:
        import wandb

        self.run.finish()
        wandb.teardown()  # finish() may return before wandb's service has written the log out


#: Logger names (the marljax extra of the same name installs each one's package).
LOGGERS = {"tensorboard": TensorBoardLogger, "wandb": WandbLogger}


def wandb_logged_steps(directory: Path, run_id: str) -> list[int]:
    """The steps of the history records in the transaction logs of the run's offline
    sessions under `directory` (what `wandb sync` uploads), in wandb's Record protobuf."""
    from wandb.proto import wandb_internal_pb2

    steps = []
    for path in sorted(directory.glob(f"offline-run-*/run-{run_id}.wandb")):
        for data in _transaction_log(path.read_bytes()):
            record = wandb_internal_pb2.Record.FromString(data)
            if record.HasField("history"):
                steps.append(record.history.step.num)
    return steps


def _transaction_log(data: bytes) -> Iterator[bytes]:
    """The records of a W&B transaction log: a header (":W&B", magic, version; 7 bytes), then
    leveldb log blocks of 32 KiB holding each record in chunks of [CRC-32 of type and data,
    length, type (1 whole, 2 first, 3 middle, 4 last), data]. Reading stops at the first
    incomplete or damaged chunk: where a killed writer stopped."""
    if not data.startswith(b":W&B"):
        return
    block, header = 32 * 1024, 7
    position, record = header, b""
    while position + header <= len(data):
        if block - position % block < header:  # too short for a chunk: padding
            position += block - position % block
            continue
        checksum, length, kind = struct.unpack_from("<IHB", data, position)
        chunk = data[position + header : position + header + length]
        if len(chunk) < length or zlib.crc32(chunk, zlib.crc32(bytes([kind]))) != checksum:
            return
        position += header + length
        record = chunk if kind in (1, 2) else record + chunk
        if kind in (1, 4):
            yield record
