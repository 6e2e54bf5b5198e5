"""Loggers: TensorBoard and W&B (offline) hold every period once, with metrics.jsonl's values,
after a stop or a kill; read back with TensorBoard's and wandb's own readers."""

import dataclasses
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
from tensorboardX import SummaryWriter

from marljax import cli
from marljax.loggers import check_loggers, open_loggers, scalars, step, wandb_logged_steps
from marljax.run import run


def record(period: int, value: float) -> dict:
    """A metrics.jsonl line of two seeds, the x axis 1,000 transitions a period."""
    steps = [1000 * period] * 2
    return {"period": period, "steps": steps, "eval_return": [value, value + 1], "q": [-value, 0.5], "finite": [True] * 2}


def points(history: list[dict], config) -> dict[str, list[tuple[int, float]]]:
    """What a logger should hold: every tag's (step, value), each period once, in order."""
    expected = {}
    for line in history:
        for tag, value in scalars(line, config).items():
            expected.setdefault(tag, []).append((step(line), value))
    return expected


def tensorboard_points(run_dir: Path) -> dict[str, list[tuple[int, float]]]:
    """The scalars TensorBoard shows (orphaned points purged), as float64 of their float32."""
    events = EventAccumulator(str(run_dir / "tensorboard"))
    events.Reload()
    return {tag: [(e.step, e.value) for e in events.Scalars(tag)] for tag in events.Tags()["scalars"]}


def as_float32(expected: dict) -> dict:
    return {tag: [(s, float(np.float32(v))) for s, v in values] for tag, values in expected.items()}


def wandb_points(run_dir: Path) -> dict[str, list[tuple[int, float]]]:
    """The history of every offline session, oldest first, read by wandb's own reader of
    transaction logs (`wandb leet inspect --json`)."""
    found = {}
    for path in sorted((run_dir / "wandb").glob("offline-run-*/run-*.wandb")):
        command = [str(Path(sys.executable).parent / "wandb"), "leet", "inspect", "--json", str(path)]
        lines = subprocess.run(command, check=True, capture_output=True, text=True).stdout.splitlines()
        for line in map(json.loads, lines):
            if line["type"] == "history":
                at = line["history"]["step"]["num"]
                for tag, value in line["history"]["item"].items():
                    if not tag.startswith("_"):
                        found.setdefault(tag, []).append((at, value))
    return found


@pytest.fixture
def offline(monkeypatch):
    """No W&B account and no network: nothing must need them."""
    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    monkeypatch.setenv("WANDB_BASE_URL", "http://127.0.0.1:9")  # a closed port, were anything to try


@pytest.mark.slow  # a training subprocess killed, then resumed
def test_a_run_logs_every_period_once_after_a_kill(tiny, tmp_path, offline):
    """Killed after period 2 was logged, before its checkpoint: the run restarts after period 1."""
    config = dataclasses.replace(tiny, seeds=2)
    run_dir = tmp_path / "logged"
    run(config, run_dir, stop_after=1, loggers=("tensorboard", "wandb"))
    first = json.loads((run_dir / "metrics.jsonl").read_text())
    orphan = {**first, "period": 2, "steps": [s + config.eval_every for s in first["steps"]], "eval_return": [9.0, 9.0]}
    with open(run_dir / "metrics.jsonl", "a") as log:
        log.write(json.dumps(orphan) + "\n")
    writer = SummaryWriter(str(run_dir / "tensorboard"))  # the killed writer
    for tag, value in scalars(orphan, config).items():
        writer.add_scalar(tag, value, step(orphan))
    writer.close()
    run(config, run_dir, stop_after=1, loggers=("tensorboard", "wandb"))  # restores period 1, trains nothing
    history = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    expected = points(history, config)
    assert history == [first] and [s for s, _ in expected["seed_1/eval_return"]] == [3000]  # warm-up and a period
    assert {"seed_0/eval_return", "mean/eval_return", "seed_1/critic_loss", "mean/episodes"} <= set(expected)
    assert tensorboard_points(run_dir) == as_float32(expected)
    assert wandb_points(run_dir) == expected
    assert len(list((run_dir / "wandb").glob("offline-run-*"))) == 2  # one run id, two sessions


def test_tensorboard_rewrites_history_and_hides_orphans(tiny, tmp_path):
    """Killed after period 3 was logged, before its checkpoint: the resumed writer reruns it."""
    config = dataclasses.replace(tiny, seeds=2)
    logger = open_loggers(["tensorboard"], tmp_path, config, [record(1, 1.0)])
    logger.write(record(2, 2.0))
    logger.write(record(3, 3.0))  # the orphan
    logger.close()
    history = [record(1, 1.0), record(2, 2.0)]  # metrics.jsonl cut back to the checkpoint
    logger = open_loggers(["tensorboard"], tmp_path, config, history)
    logger.write(record(3, 3.5))  # the rerun
    logger.write(record(4, 4.0))
    logger.close()
    assert tensorboard_points(tmp_path) == as_float32(points([*history, record(3, 3.5), record(4, 4.0)], config))


def test_wandb_logs_each_step_in_one_session(tiny, tmp_path, offline):
    """A session whose log a kill lost, then two that resume the same run id."""
    config = dataclasses.replace(tiny, seeds=2)
    history = [record(period, float(period)) for period in range(1, 5)]
    logger = open_loggers(["wandb"], tmp_path, config, [])
    logger.write(history[0])
    logger.close()
    killed = next((tmp_path / "wandb").glob("offline-run-*/run-*.wandb"))
    killed.write_bytes(killed.read_bytes()[:7])  # what SIGKILL leaves before wandb's first flush: the header
    logger = open_loggers(["wandb"], tmp_path, config, history[:1])  # logs period 1 again
    logger.write(history[1])
    logger.close()
    logger = open_loggers(["wandb"], tmp_path, config, history[:2])  # logs nothing again
    logger.write(history[2])
    logger.write(history[2])  # not twice
    logger.write(history[3])
    logger.close()
    run_id = (tmp_path / "wandb" / "run_id").read_text().strip()
    assert wandb_points(tmp_path) == points(history, config)
    assert wandb_logged_steps(tmp_path / "wandb", run_id) == [1000, 2000, 3000, 4000]


def test_the_command_line_passes_loggers_and_refuses_unknown_ones(monkeypatch, tmp_path):
    passed = {}

    def stop(config, run_dir, **options):
        passed.update(options)
        raise ValueError("stopped before training")

    monkeypatch.setattr(cli, "run", stop)
    with pytest.raises(SystemExit, match="stopped before training"):
        cli.main(["train", "--logger", "tensorboard", "wandb", "--runs-dir", str(tmp_path)])
    assert passed["loggers"] == ("tensorboard", "wandb")
    with pytest.raises(SystemExit):  # tyro knows the names
        cli.main(["train", "--logger", "mlflow", "--runs-dir", str(tmp_path)])


def test_unknown_and_missing_loggers_are_refused(monkeypatch):
    with pytest.raises(ValueError, match="unknown logger 'mlflow'; available: tensorboard, wandb"):
        check_loggers(["tensorboard", "mlflow"])
    monkeypatch.setattr(importlib.util, "find_spec", lambda name: None)
    with pytest.raises(ValueError, match=r"the wandb logger needs wandb: pip install 'marljax\[wandb\]'"):
        check_loggers(["wandb"])
