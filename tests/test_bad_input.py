"""Bad input (issue 9): each refused with a one-line error before anything compiles, or
handled as documented (cut log lines, concurrent runs, Ctrl-C)."""

import dataclasses
import fcntl
import json
import os
import signal
import stat
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import pytest

import envs
from marljax import cli, report
from marljax import run as run_module
from marljax import train as train_module
from marljax.run import config_from_json, config_to_json, load_config, read_history, run
from marljax.train import make_train, make_trainer


def cli_error(args, tmp_path) -> str:
    """The message `marljax train ARGS` exits with."""
    with pytest.raises(SystemExit) as raised:
        cli.main(["train", *args, "--runs-dir", str(tmp_path)])
    return str(raised.value.code)


@pytest.fixture
def memory(monkeypatch):
    """16 GiB available, whatever this machine has."""
    monkeypatch.setattr(train_module, "available_memory", lambda n_seeds: (16 * 2**30, "this machine's RAM"))


# --- 1. sizes that would compile for ever -------------------------------------------------
def test_too_many_agents_are_refused_with_the_maximum(tmp_path):
    assert "cn: n_agents must be an integer in 1..32 (the N (N - 1) / 2 pair interactions" in cli_error(
        ["--n-agents", "1000"], tmp_path
    )
    with pytest.raises(ValueError, match=r"waterworld: n_agents must be an integer in 1\.\.64 .*, got 65"):
        envs.make("waterworld", n_agents=65)
    assert envs.make("cn", n_agents=32).n_agents == 32


def test_too_many_seeds_are_refused_by_their_memory(tmp_path, memory):
    message = cli_error(["--seeds", "1000"], tmp_path)
    assert message.startswith("error: the replay buffers need 470.3 GiB (buffer_size 1,000,000 x 505 bytes per transition")
    assert "x 1000 seed(s)), but this machine's RAM has 16.0 GiB available; lower buffer_size or seeds" in message
    assert not (tmp_path / "cn_maddpg").exists()


# --- 2. buffers larger than the machine ---------------------------------------------------
def test_a_buffer_larger_than_memory_is_refused(tiny, tmp_path, memory):
    assert "buffer_size must be an integer in 1..2147483647" in cli_error(["--buffer-size", str(10**12)], tmp_path)
    with pytest.raises(ValueError, match="buffer_size must be an integer in 1..2147483647"):
        make_train(dataclasses.replace(tiny, buffer_size=10**12))
    with pytest.raises(ValueError, match=r"replay buffers need 448\.9 GiB \(buffer_size 2,000,000,000 x 241 bytes"):
        make_train(dataclasses.replace(tiny, buffer_size=2_000_000_000))


def test_a_checkpointed_run_on_an_accelerator_needs_host_memory_for_the_buffers_copy(tiny, tmp_path, monkeypatch):
    """orbax copies the state into host RAM after each period while an accelerator trains
    on: the buffers must fit in the host too."""
    monkeypatch.setattr(train_module, "available_memory", lambda n_seeds: (16 * 2**30, "1 H100 device(s)"))
    monkeypatch.setattr(train_module, "host_memory", lambda: 8 * 2**30)
    config = dataclasses.replace(tiny, buffer_size=45_000_000)  # 10.1 GiB: 45 million transitions of 241 bytes
    assert make_trainer(config).learner.buffer_bytes == 45_000_000 * 241  # fits the device: built, nothing refused
    monkeypatch.setattr(run_module, "_compiled", lambda *args: pytest.fail("compiled before the memory was checked"))
    message = r"on 1 H100 device\(s\), and the checkpoint's copy of them as much of this machine's RAM, which has 8\.0"
    with pytest.raises(ValueError, match=message):
        run(config, tmp_path / "run")
    assert not (tmp_path / "run").exists()


def test_a_checkpointed_run_on_a_cpu_needs_room_for_its_writes_too(tiny, tmp_path, monkeypatch):
    """On a CPU orbax copies what it writes, so a checkpointed run needs about 3.6 times its
    buffers: 10.1 GiB of them are refused with 16 GiB available, 3.4 GiB accepted (the run
    gets as far as compiling), and a run without checkpoints builds with the 10.1."""
    monkeypatch.setattr(train_module, "available_memory", lambda n_seeds: (16 * 2**30, train_module.HOST))

    def compiled(*args):
        raise RuntimeError("compiling")

    monkeypatch.setattr(run_module, "_compiled", compiled)
    big = dataclasses.replace(tiny, buffer_size=45_000_000)  # 10.1 GiB: 45 million transitions of 241 bytes
    message = r"replay buffers need 10\.1 GiB .*, and a run that writes checkpoints on a CPU about 3.6 times that \(36\.4 GiB"
    with pytest.raises(ValueError, match=message):
        run(big, tmp_path / "run")
    assert not (tmp_path / "run").exists()
    assert make_trainer(big).learner.buffer_bytes == 45_000_000 * 241
    with pytest.raises(RuntimeError, match="compiling"):
        run(dataclasses.replace(tiny, buffer_size=15_000_000), tmp_path / "run")


def test_available_memory_is_the_machines():
    available, where = train_module.available_memory(1)
    assert available > 2**20 and where


# --- 3. and 9. config types ----------------------------------------------------------------
@pytest.mark.parametrize("flag", ["--lr-critic", "--lr-actor", "--ou-sigma"])
@pytest.mark.parametrize("value", ["inf", "nan"])
def test_infinite_and_nan_settings_are_refused(tmp_path, flag, value):
    name = flag[2:].replace("-", "_")
    assert cli_error([flag, value], tmp_path) == f"error: {name} must be a finite number, got {value}"


@pytest.mark.parametrize(
    "change, message",
    [
        ({"lr_critic": float("inf")}, "lr_critic must be a finite number, got inf"),
        ({"gamma": float("nan")}, "gamma must be a finite number, got nan"),
        ({"lr_actor": "abc"}, "lr_actor must be a finite number, got 'abc'"),
        ({"gamma": "0.9"}, "gamma must be a finite number, got '0.9'"),
        ({"gamma": None}, "gamma must be a finite number, got None"),
        ({"tau": True}, "tau must be a finite number, got True"),
        ({"actor_hidden": 32}, "actor_hidden must be a tuple of integers, got 32"),
        ({"critic_hidden": (16, "16")}, r"critic_hidden must be a tuple of integers, got \(16, '16'\)"),
        ({"batch_size": 128.0}, "batch_size must be an integer, got 128.0"),
        ({"n_agents": "2"}, "n_agents must be an integer or None, got '2'"),
        ({"share_params": 1}, "share_params must be True or False, got 1"),
        ({"noise": "pink"}, "noise must be 'ou' or 'gaussian', got 'pink'"),
    ],
)
def test_wrongly_typed_config_fields_are_refused(tiny, change, message):
    with pytest.raises(ValueError, match=message):
        make_trainer(dataclasses.replace(tiny, **change))


def test_a_list_config_equals_its_resumed_config(tiny, tmp_path):
    config = dataclasses.replace(tiny, actor_hidden=[16], critic_hidden=[16, 16])
    assert config.actor_hidden == (16,) and config.critic_hidden == (16, 16)
    assert config_from_json(config_to_json(config)) == config
    run_module._prepare_dir(tmp_path / "r", config, overwrite=False).close()
    assert load_config(tmp_path / "r") == config
    run_module._prepare_dir(tmp_path / "r", config, overwrite=False).close()  # the resume check passes


# --- 4. and 5. run folders ----------------------------------------------------------------
@pytest.mark.parametrize("name", ["../escaped", "/tmp/absolute", "a/b", "..", ".", ""])
def test_names_that_are_not_one_folder_are_refused(tmp_path, name):
    runs = tmp_path / "runs"
    message = cli_error(["--name", name], runs)
    assert message == f"error: name must be a single folder name under runs_dir (no '/', not '.' or '..'), got {name!r}"
    assert not runs.exists() and not (tmp_path / "escaped").exists()


def test_a_run_folder_or_runs_dir_that_is_a_file_is_refused(tiny, tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(ValueError, match=f"{tmp_path}/file is a file, but the run folder must be a folder"):
        run(tiny, tmp_path / "file")
    message = cli_error(["--name", "x"], tmp_path / "file")
    assert message.startswith(f"error: {tmp_path}/file is a file, but runs_dir (or a folder above it) must be a folder")
    with pytest.raises(ValueError, match=f"{tmp_path}/file is a file, but runs_dir"):
        run(tiny, tmp_path / "file" / "deeper" / "run")


def test_a_run_folder_that_cannot_be_made_is_refused(tiny, tmp_path):
    """Works as root too: a name longer than the file system allows."""
    with pytest.raises(ValueError, match="cannot create or write the run folder .*: File name too long"):
        run(tiny, tmp_path / ("x" * 300))


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders; the case above covers the path")
def test_a_run_folder_that_cannot_be_written_is_refused(tiny, tmp_path):
    (tmp_path / "locked").mkdir(mode=0o555)
    with pytest.raises(ValueError, match="cannot create or write the run folder .*: Permission denied"):
        run(tiny, tmp_path / "locked")
    with pytest.raises(ValueError, match="cannot create or write the run folder .*: Permission denied"):
        run(tiny, tmp_path / "locked" / "run")


# --- 6. a cut metrics line ----------------------------------------------------------------
def write_log(run_dir, *lines):
    run_dir.mkdir(exist_ok=True)
    (run_dir / "metrics.jsonl").write_text("".join(lines))


def test_a_cut_last_metrics_line_is_dropped(tmp_path):
    whole = [json.dumps({"period": p, "eval_return": [1.0]}) + "\n" for p in (1, 2)]
    write_log(tmp_path, *whole, '{"period": 3, "eval_ret')  # a kill mid-write
    assert [r["period"] for r in read_history(tmp_path, 2)] == [1, 2]
    assert (tmp_path / "metrics.jsonl").read_text() == "".join(whole)
    write_log(tmp_path, *whole, whole[0][:10] + "\n\n")  # a cut line, newline and all
    assert [r["period"] for r in read_history(tmp_path, 2)] == [1, 2]
    write_log(tmp_path, *whole, json.dumps({"period": 3}) + "\n")  # a whole line past the checkpoint
    assert [r["period"] for r in read_history(tmp_path, 2)] == [1, 2]


def test_a_log_without_every_period_of_the_checkpoint_is_refused(tmp_path):
    write_log(tmp_path, *[json.dumps({"period": p}) + "\n" for p in (1, 2, 4)])
    with pytest.raises(ValueError, match="does not hold periods 1 to 4 of the checkpoint \\(it holds 1-2, 4\\)"):
        read_history(tmp_path, 4)
    (tmp_path / "metrics.jsonl").unlink()
    with pytest.raises(ValueError, match="does not hold periods 1 to 3 of the checkpoint \\(it holds none\\).*--overwrite"):
        read_history(tmp_path, 3)
    assert read_history(tmp_path, 0) == []  # nothing saved yet: nothing to hold


def test_a_damaged_metrics_line_before_the_last_is_refused(tmp_path):
    write_log(tmp_path, '{"period": 1}\n', "garbage\n", '{"period": 3}\n')
    with pytest.raises(ValueError, match=f"{tmp_path}/metrics.jsonl, line 2: not a metrics record \\('garbage'\\)"):
        read_history(tmp_path, 3)


def test_an_atomic_write_syncs_the_file_and_then_its_folder(tmp_path, monkeypatch):
    synced = []
    real_fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: synced.append(stat.S_ISDIR(os.fstat(fd).st_mode)) or real_fsync(fd))
    report.write_atomically(tmp_path / "eval.json", '{"return": 1}')
    assert (tmp_path / "eval.json").read_text() == '{"return": 1}' and [p.name for p in tmp_path.iterdir()] == ["eval.json"]
    assert synced == [False, True]  # the temporary file's data, then the rename in the folder


# --- 7. two runs into one folder ----------------------------------------------------------
def test_a_held_run_folder_is_refused(tiny, tmp_path):
    (tmp_path / "r").mkdir()
    with open(tmp_path / "r" / ".lock", "w") as other:  # another run's lock
        other.write("12345\n")
        other.flush()
        fcntl.flock(other, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(ValueError, match="r is in use by another run \\(process 12345\\); wait for it to end"):
            run(tiny, tmp_path / "r")
    run_module._prepare_dir(tmp_path / "r", tiny, overwrite=False).close()  # released with its holder


# --- 8. Ctrl-C ------------------------------------------------------------------------------
@pytest.mark.slow  # a training subprocess, then a resume
@pytest.mark.parametrize(("stop", "name"), [(signal.SIGINT, "Ctrl-C"), (signal.SIGTERM, "SIGTERM")])
def test_ctrl_c_or_sigterm_stops_cleanly_and_the_run_resumes(tiny, tmp_path, stop, name):
    """SIGINT (or a scheduler's SIGTERM) once a period is logged: a second run into the folder
    is refused meanwhile; the first exits 130 (143) saying where it stopped, log and
    checkpoint agree, and it resumes."""
    # Far more periods than it runs before the signal: a period of these tiny networks takes
    # a fraction of a second, and 40 of them ended before the signal on a loaded machine.
    periods = 400
    flags = [
        "--env", "cn", "--n-agents", "2", "--total-steps", str(1_000 + 2_000 * periods), "--learning-starts", "1000",
        "--eval-every", "2000", "--buffer-size", "5000", "--batch-size", "128", "--actor-hidden", "16",
        "--critic-hidden", "16", "--eval-episodes", "8", "--final-eval-episodes", "16",
        "--runs-dir", str(tmp_path), "--name", "stopped",
    ]  # fmt: skip
    command = [sys.executable, "-m", "marljax.cli", "train", *flags]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    log = tmp_path / "stopped" / "metrics.jsonl"
    deadline = time.time() + 300
    while not (log.exists() and log.read_text()) and process.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    try:
        with pytest.raises(SystemExit, match="stopped is in use by another run \\(process \\d+\\)"):
            cli.main(["train", *flags])
    finally:
        process.send_signal(stop)
        _, stderr = process.communicate(timeout=120)
    assert process.returncode == 128 + stop, stderr
    assert "Traceback" not in stderr and "Event loop" not in stderr and f"stopped by {name} after" in stderr
    saved = int(stderr.split("after evaluation period ")[1].split()[0])
    assert (
        f"of {periods} (saved in" in stderr and "run the same command again, without --overwrite, to resume from there" in stderr
    )
    run_dir = tmp_path / "stopped"
    assert [json.loads(line)["period"] for line in log.read_text().splitlines()] == list(range(1, saved + 1))
    before = log.read_text()
    resumed = run(load_config(run_dir), run_dir, stop_after=saved)  # restores, then stops (the SIGKILL test goes on)
    assert len(resumed.history) == saved and int(resumed.state.steps[0]) == 1_000 + 2_000 * saved
    assert log.read_text() == before


def test_ctrl_c_while_a_checkpoint_starts_waits_for_it():
    before = signal.getsignal(signal.SIGINT)
    finished = []
    with pytest.raises(KeyboardInterrupt):
        with run_module._deferred_interrupt():
            signal.raise_signal(signal.SIGINT)  # to this, the main, thread; os.kill may reach another thread
            time.sleep(0.01)  # the signal is handled here, by the deferring handler
            finished.append(True)
    assert finished == [True] and signal.getsignal(signal.SIGINT) is before


def test_sigterm_stops_a_run_as_ctrl_c_does_and_waits_for_a_checkpoint():
    before = signal.getsignal(signal.SIGTERM)
    finished = []
    with run_module._stop_on_sigterm():
        with pytest.raises(KeyboardInterrupt):
            signal.raise_signal(signal.SIGTERM)  # outside a checkpoint: at once
        with pytest.raises(KeyboardInterrupt):
            with run_module._deferred_interrupt():
                signal.raise_signal(signal.SIGTERM)
                time.sleep(0.01)
                finished.append(True)  # the block ends first
        assert signal.getsignal(signal.SIGTERM) is run_module._raise_stopped
    assert finished == [True] and signal.getsignal(signal.SIGTERM) is before


# --- 9. the environment API's argument types ------------------------------------------------
@pytest.fixture(scope="module")
def cn_and_state():
    env = envs.make("cn", n_agents=3)
    return env, env.reset(jax.random.key(0))[1]


def test_env_step_says_what_it_expected(cn_and_state):
    env, state = cn_and_state
    key = jax.random.key(0)
    with pytest.raises(ValueError, match=r"cn: actions must be an array of shape \(3,\) \(integers in 0..4\), got list"):
        env.step(key, state, [0, 1, 2])
    _, other = envs.make("waterworld").reset(key)
    with pytest.raises(ValueError, match="cn: state must be a NavigationState from this environment's reset, got Waterworld"):
        env.step(key, other, env.sample_actions(key))
    with pytest.raises(ValueError, match="cn: state must be a NavigationState .* got dict"):
        jax.jit(env.step)(key, {"time": 0}, env.sample_actions(key))
    with pytest.raises(ValueError, match=r"cn: key must be a JAX PRNG key \(jax.random.key\(seed\)\), got int"):
        env.step(0, state, env.sample_actions(key))
    with pytest.raises(ValueError, match="cn: key must be a JAX PRNG key"):
        env.reset("seed")
    with pytest.raises(ValueError, match="cn: params must be a NavigationParams or None, got WaterworldParams"):
        env.reset(key, envs.make("waterworld").default_params)
    vec = envs.VecEnv(env, 4)
    with pytest.raises(ValueError, match=r"cn: VecEnv actions must be an array of shape \(4, 3\)"):
        vec.step(key, vec.reset(key)[1], [[0, 1, 2]] * 4)


def test_nan_continuous_actions_are_refused_eagerly_and_not_checked_under_jit():
    env = envs.make("cn", n_agents=2, continuous=True)
    key = jax.random.key(0)
    _, state = env.reset(key)
    bad = jnp.zeros((2, 2)).at[0, 0].set(jnp.nan)
    with pytest.raises(ValueError, match="cn: continuous actions must be finite, got NaN or inf"):
        env.step(key, state, bad)
    with pytest.raises(ValueError, match=r"cn: continuous actions must be floats in \[-1, 1\], got dtype int32"):
        env.step(key, state, jnp.zeros((2, 2), jnp.int32))
    obs, *_ = jax.jit(env.step)(key, state, bad)  # documented: no check in the compiled step
    assert obs.shape == (2, env.obs_dim)


def test_an_unknown_setting_name_is_refused_by_replace(tiny):
    with pytest.raises(ValueError, match="TrainConfig has no field or algorithm setting 'memory_sise'"):
        tiny.replace(memory_sise=3)
