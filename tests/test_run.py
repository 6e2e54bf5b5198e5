"""Runs on disk: outputs, resume after a stop or a SIGKILL, refusals, divergence, the CLI."""

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import numpy as np
import pytest
import tyro

from marljax import cli
from marljax import run as run_module
from marljax.checkpoint import Checkpointer
from marljax.run import TrainingDiverged, run


def final_actor(run_dir: Path, like):
    checkpointer = Checkpointer(run_dir / "checkpoints")
    state, step = checkpointer.restore(like)
    checkpointer.close()
    return step, [np.asarray(x) for x in jax.tree.leaves(state.actor)]


def damage(run_dir: Path, step: int) -> None:
    """Overwrites the array data of the run's checkpoint of `step`."""
    for path in (run_dir / "checkpoints" / str(step)).rglob("*"):
        if path.is_file() and path.stat().st_size > 0 and path.parent.name == "d":
            path.write_bytes(b"not a checkpoint")


@pytest.fixture(scope="module")
def finished(tiny, tmp_path_factory):
    """One uninterrupted two-seed run: the reference of the resume tests."""
    config = dataclasses.replace(tiny, seeds=2)
    return config, run(config, tmp_path_factory.mktemp("runs") / "whole")


def test_a_run_writes_its_folder(finished):
    config, result = finished
    names = {p.name for p in result.run_dir.iterdir()}
    assert {"config.json", "metrics.jsonl", "checkpoints", "curves.png", "eval.json", "eval.md", "episode.gif"} <= names
    lines = (result.run_dir / "metrics.jsonl").read_text().splitlines()
    assert len(lines) == 2 and len(json.loads(lines[0])["eval_return"]) == 2  # two periods, two seeds
    record = json.loads((result.run_dir / "eval.json").read_text())
    assert record["seeds"] == [0, 1] and record["episodes_per_seed"] == config.final_eval_episodes
    assert set(record["metrics"]) >= {"return", "distance", "collisions"}
    table = (result.run_dir / "eval.md").read_text()
    assert "| cn | Reward |" in table and "Average distance" in table and "# collisions" in table
    assert (result.run_dir / "curves.png").stat().st_size > 10_000


def test_a_checkpoint_restores_into_the_states_shapes_as_into_the_state(finished):
    """A resumed run reads into `jax.eval_shape` of its state (no second state in memory)."""
    config, whole = finished
    checkpointer = Checkpointer(whole.run_dir / "checkpoints")
    shapes = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=x.sharding), whole.state)
    (from_state, step), (from_shapes, same_step) = checkpointer.restore(whole.state), checkpointer.restore(shapes)
    checkpointer.close()
    assert step == same_step == 2
    for a, b in zip(jax.tree.leaves(from_shapes), jax.tree.leaves(from_state)):
        assert a.dtype == b.dtype and a.sharding == b.sharding  # keys too: typed, with their implementation
        if jax.dtypes.issubdtype(a.dtype, jax.dtypes.prng_key):
            a, b = jax.random.key_data(a), jax.random.key_data(b)
        np.testing.assert_array_equal(a, b)


def test_on_a_cpu_each_period_waits_for_its_checkpoint(tiny, tmp_path, monkeypatch):
    """The state is in host RAM already: writing behind the next period would copy it whole."""
    on_disk = []

    class Watching(Checkpointer):
        def save(self, step, state):
            super().save(step, state)
            on_disk.append((self.directory / str(step)).is_dir())  # orbax renames a finished write into place

    monkeypatch.setattr(run_module, "Checkpointer", Watching)
    run(tiny, tmp_path / "run", finish=False)
    assert on_disk[:2] == [True, True]  # each period's own checkpoint is on disk before the next period


@pytest.mark.slow  # trains past the stop and compares two whole runs
def test_a_stopped_run_resumes_to_the_same_end(finished, tmp_path):
    config, whole = finished
    part = run(config, tmp_path / "part", stop_after=1)
    assert len(part.history) == 1 and not part.summary
    resumed = run(config, tmp_path / "part")
    assert len(resumed.history) == 2
    for a, b in zip(jax.tree.leaves(resumed.state.actor), jax.tree.leaves(whole.state.actor)):
        np.testing.assert_array_equal(a, b)
    assert resumed.summary == whole.summary


@pytest.mark.slow
def test_a_killed_run_resumes_to_the_same_end(finished, tmp_path):
    """SIGKILL the CLI once a checkpoint is written, then run the same command again."""
    config, whole = finished
    config = dataclasses.replace(config, total_steps=1_000 + 2_000 * 6)  # six periods, for a window to kill in
    reference = run(config, tmp_path / "reference")
    flags = [
        "--env", "cn", "--n-agents", "2", "--seeds", "2", "--total-steps", str(config.total_steps),
        "--learning-starts", "1000", "--eval-every", "2000", "--buffer-size", "5000", "--batch-size", "128",
        "--actor-hidden", "16", "--critic-hidden", "16", "--eval-episodes", "8", "--final-eval-episodes", "16",
        "--runs-dir", str(tmp_path), "--name", "killed",
    ]  # fmt: skip
    command = [sys.executable, "-m", "marljax.cli", "train", *flags]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    checkpoints = tmp_path / "killed" / "checkpoints"
    deadline = time.time() + 300
    while not (checkpoints / "2").is_dir() and process.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    latest = Checkpointer(checkpoints).latest_step()
    assert latest is not None and latest < 6, "the kill should land mid-run"
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    step, actor = final_actor(tmp_path / "killed", reference.state)
    assert step == 6
    for a, b in zip(actor, jax.tree.leaves(reference.state.actor)):
        np.testing.assert_array_equal(a, b)


def test_resuming_with_another_config_is_refused(finished, tmp_path):
    config, whole = finished
    shutil.copytree(whole.run_dir, tmp_path / "copy")
    with pytest.raises(ValueError, match="holds a run with another config \\(differs in: lr_actor\\)"):
        run(dataclasses.replace(config, lr_actor=3e-4), tmp_path / "copy")


def test_a_damaged_checkpoint_is_refused_clearly(finished, tmp_path, monkeypatch):
    """Its array data damaged: one clear error, saying what deleting it does, and nothing else
    printed (orbax's abandoned reads used to print `RuntimeError: Event loop is closed`)."""
    config, whole = finished
    shutil.copytree(whole.run_dir, tmp_path / "damaged")
    damage(tmp_path / "damaged", step=2)
    printed = []
    monkeypatch.setattr(sys, "unraisablehook", printed.append)
    with pytest.raises(ValueError, match="cannot read the checkpoint .*; deleting that folder resumes from step 1"):
        run(config, tmp_path / "damaged")
    time.sleep(0.5)  # the abandoned reads finish
    assert printed == []


def test_cli_eval_reads_an_earlier_checkpoint_when_the_latest_is_damaged(finished, capsys, tmp_path):
    config, whole = finished
    shutil.copytree(whole.run_dir, tmp_path / "damaged")
    damage(tmp_path / "damaged", step=2)
    with pytest.raises(SystemExit, match="cannot read the actors .*; `marljax eval --step 1` reads the one before it"):
        cli.main(["eval", str(tmp_path / "damaged")])
    with pytest.raises(SystemExit, match="no checkpoint of step 7 in .*; its steps: 1, 2"):
        cli.main(["eval", str(tmp_path / "damaged"), "--step", "7"])
    capsys.readouterr()
    cli.main(["eval", str(tmp_path / "damaged"), "--step", "1"])
    assert "checkpoint after 1 of 2" in capsys.readouterr().out
    assert json.loads((tmp_path / "damaged" / "eval_step_1.json").read_text())["seeds"] == [0, 1]
    assert (tmp_path / "damaged" / "eval.json").read_text() == (whole.run_dir / "eval.json").read_text()


def test_divergence_stops_the_run_and_saves_nothing_bad(tiny, tmp_path):
    config = dataclasses.replace(tiny, lr_critic=1e30, lr_actor=1e30)
    with pytest.raises(TrainingDiverged, match=r"NaN or inf .* evaluation period 1 of 2 .* seeds \[0\]; no checkpoint was"):
        run(config, tmp_path / "nan")
    assert Checkpointer(tmp_path / "nan" / "checkpoints").latest_step() is None


def test_cli_list_and_errors(capsys, tmp_path):
    cli.main(["list"])
    out = capsys.readouterr().out
    assert "sync_cn" in out and "maddpg" in out and "ma_maddpg" in out
    with pytest.raises(
        SystemExit, match="unknown algorithm 'qmix'; available: ddpg, maddpg, ma_maddpg, md_maddpg, commnet, maac"
    ):
        cli.main(["train", "--algo", "qmix", "--runs-dir", str(tmp_path)])
    with pytest.raises(SystemExit, match="batch_size \\(2000000\\) must not exceed buffer_size"):
        cli.main(["train", "--batch-size", "2000000", "--runs-dir", str(tmp_path)])
    with pytest.raises(SystemExit, match="is not a run folder"):
        cli.main(["eval", str(tmp_path)])


def test_cli_eval_writes_another_episode_count_beside_the_training_s(finished, capsys, tmp_path):
    config, whole = finished
    shutil.copytree(whole.run_dir, tmp_path / "copy")
    trained = (tmp_path / "copy" / "eval.json").read_text()
    cli.main(["eval", str(tmp_path / "copy"), "--episodes", "8"])
    out = capsys.readouterr().out
    assert "checkpoint after 2 of 2" in out and "Reward" in out
    assert json.loads((tmp_path / "copy" / "eval_episodes_8.json").read_text())["episodes_per_seed"] == 8
    assert (tmp_path / "copy" / "eval.json").read_text() == trained  # the training's own evaluation stays
    with pytest.raises(SystemExit, match="--episodes must be an integer >= 1 \\(episodes per seed\\), got 0"):
        cli.main(["eval", str(tmp_path / "copy"), "--episodes", "0"])
    with pytest.raises(SystemExit, match="message_noise needs an algorithm whose agents exchange messages; maddpg"):
        cli.main(["eval", str(tmp_path / "copy"), "--message-noise", "1.0"])
    # CN's observations grow with N (the N-independent case is tests/test_conformance.py's).
    with pytest.raises(SystemExit, match="trained on cn \\(observations of 12, actions of 5\\); cn has observations of 18"):
        cli.main(["eval", str(tmp_path / "copy"), "--n-agents", "3"])


def test_cli_algorithm_settings_keep_their_flags_in_groups(capsys):
    parsed = tyro.cli(cli.Train, args=["--algo", "md_maddpg", "--memory-size", "7", "--comm-steps", "3"])
    assert parsed.config.md_maddpg.memory_size == 7 and parsed.config.commnet.comm_steps == 3
    with pytest.raises(SystemExit):
        tyro.cli(cli.Train, args=["--help"])
    help_text = capsys.readouterr().out
    assert "md-maddpg options" in help_text and "maac options" in help_text and "--memory-size" in help_text


def test_a_run_folder_written_before_the_settings_groups_evaluates_to_its_numbers(tmp_path):
    """tests/data/old_md_maddpg_run was written by commit 9b7e9f2 (flat MD-MADDPG fields in
    config.json, a train state without masks or auxiliary models); `marljax eval` reads its
    actors and reproduces the evaluation that commit wrote."""
    run_dir = tmp_path / "old"
    shutil.copytree(Path(__file__).parent / "data" / "old_md_maddpg_run", run_dir)
    written = json.loads((run_dir / "eval.json").read_text())
    assert "memory_size" in json.loads((run_dir / "config.json").read_text())  # the old layout
    cli.main(["eval", str(run_dir)])
    again = json.loads((run_dir / "eval.json").read_text())
    for name, metric in written["metrics"].items():
        np.testing.assert_allclose(again["metrics"][name]["per_seed_mean"], metric["per_seed_mean"], rtol=1e-6, err_msg=name)
