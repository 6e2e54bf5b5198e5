"""Checkpoints of the whole train state with orbax-checkpoint.

A checkpoint holds everything the run needs to go on exactly as if it had not stopped:
parameters, optimiser states, target networks, the replay buffer, the environments'
states and the keys. orbax writes each step to a temporary folder and renames it when
complete, so a run killed mid-save (even by SIGKILL) leaves its previous checkpoint
intact; `latest_step` only ever sees finished ones. The config that wrote the
checkpoints sits beside them (`config.json` in the run folder): resuming with another
config is refused before anything is read.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp
from absl import logging as absl_logging


def _is_key(x: Any) -> bool:
    return hasattr(x, "dtype") and jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key)


def _savable(tree: Any) -> Any:
    """Typed PRNG keys as their raw data, which orbax can write."""
    return jax.tree.map(lambda x: jax.random.key_data(x) if _is_key(x) else x, tree)


def _abstract(x: Any) -> jax.ShapeDtypeStruct:
    """The shape, dtype and placement orbax reads a leaf into (a key as its raw data), from an
    array or from an abstract one (`jax.eval_shape`), so that restoring needs no state in memory."""
    if _is_key(x):
        data = jax.eval_shape(jax.random.key_data, x)
        return jax.ShapeDtypeStruct(data.shape, data.dtype, sharding=x.sharding)
    return ocp.utils.to_shape_dtype_struct(x)


def _restored(tree: Any, like: Any) -> Any:
    def rewrap(x, ref):
        if not _is_key(ref):
            return x
        # An abstract key has no implementation to ask; the default one must give its dtype.
        key = jax.random.wrap_key_data(x, impl=jax.random.key_impl(ref) if isinstance(ref, jax.Array) else None)
        if key.dtype != ref.dtype:
            raise ValueError(f"the checkpoint's keys are read as {key.dtype}, the state's are {ref.dtype}")
        return key

    return jax.tree.map(rewrap, tree, like)


def _drop_late_reads(previous: Any) -> None:
    """After a failed restore, orbax closes its event loop while tensorstore still has the
    other arrays' reads in flight; as each finishes, its callback finds the loop closed and
    Python prints `RuntimeError: Event loop is closed` (an unraisable exception, from no
    frame of ours). Those reads are abandoned, so exactly that notice is dropped; every
    other unraisable exception goes to the previous hook."""
    if getattr(sys.unraisablehook, "drops_late_reads", False):
        return

    def hook(unraisable: Any) -> None:
        error = unraisable.exc_value
        if not (isinstance(error, RuntimeError) and str(error) == "Event loop is closed" and unraisable.object is None):
            previous(unraisable)

    hook.drops_late_reads = True
    sys.unraisablehook = hook


class Checkpointer:
    """Saves and restores train states under `directory`, keeping the newest `keep`, each
    written behind the caller (`write_behind`, orbax's asynchronous save) or before `save`
    returns."""

    def __init__(self, directory: str | Path, keep: int = 2, write_behind: bool = True):
        self.directory = Path(directory).absolute()
        options = ocp.CheckpointManagerOptions(max_to_keep=keep, create=True, enable_async_checkpointing=write_behind)
        self.manager = ocp.CheckpointManager(self.directory, options=options)
        self.closed = False

    def latest_step(self) -> int | None:
        return self.manager.latest_step()

    def save(self, step: int, state: Any) -> None:
        """Writes `state` as `step`. Writing behind, returns once the arrays are copied off
        the device (training goes on while the files are written; `close` waits for them);
        otherwise once the checkpoint is on disk."""
        self.manager.save(step, args=ocp.args.StandardSave(_savable(state)))

    def restore(self, like: Any, step: int | None = None) -> tuple[Any, int]:
        """The state at `step` (default: the latest), shaped and placed like `like`: a state
        or its `jax.eval_shape`, which spares a second copy of the buffers while reading."""
        step = self.latest_step() if step is None else step
        if step is None:
            raise ValueError(f"no checkpoint in {self.directory}")
        abstract = jax.tree.map(_abstract, like)
        _drop_late_reads(sys.unraisablehook)  # should this restore fail
        verbosity = absl_logging.get_verbosity()
        absl_logging.set_verbosity(absl_logging.FATAL)  # orbax logs what the error below says
        try:
            restored = self.manager.restore(step, args=ocp.args.StandardRestore(abstract))
        except Exception as error:  # orbax raises many kinds; all mean the same to the user
            earlier = [s for s in self.manager.all_steps() if s < step]
            then = f"resumes from step {max(earlier)}" if earlier else "starts the run again"
            raise ValueError(
                f"cannot read the checkpoint at {self.directory / str(step)}: it is damaged or was written by another"
                f" config or an earlier version of marljax ({type(error).__name__}: {str(error)[:300]}); deleting that"
                f" folder {then} (`marljax eval` still reads the actors of an earlier version's checkpoint)"
            ) from error
        finally:
            absl_logging.set_verbosity(verbosity)
        shapes = [np.shape(x) for x in jax.tree.leaves(restored)]
        expected = [np.shape(x) for x in jax.tree.leaves(abstract)]
        if shapes != expected:
            raise ValueError(f"the checkpoint at {self.directory / str(step)} does not match this config's train state")
        return _restored(restored, like), step

    def restore_actors(self, like: Any, step: int | None = None) -> tuple[Any, int]:
        """Only the actor parameters of the state at `step` (default: the latest), shaped like
        `like`: what an evaluation needs. It reads checkpoints of any version of the train
        state whose actors have this layout (runs written before fields were added to it)."""
        steps = sorted(self.manager.all_steps())
        step = self.latest_step() if step is None else step
        if step is None:
            raise ValueError(f"no checkpoint in {self.directory}")
        if step not in steps:
            raise ValueError(f"no checkpoint of step {step} in {self.directory}; its steps: {', '.join(map(str, steps))}")
        abstract = {"actor": jax.tree.map(ocp.utils.to_shape_dtype_struct, like)}
        here = jax.sharding.SingleDeviceSharding(jax.devices()[0])  # an evaluation's actors live on one device
        restore_args = jax.tree.map(lambda _: ocp.ArrayRestoreArgs(sharding=here), abstract)
        path = self.directory / str(step) / "default"
        try:
            with ocp.PyTreeCheckpointer() as reader:
                args = ocp.args.PyTreeRestore(item=abstract, restore_args=restore_args, partial_restore=True)
                restored = reader.restore(path, args=args)
        except Exception as error:  # orbax raises many kinds; all mean the same to the user
            earlier = [s for s in steps if s < step]
            hint = f"; `marljax eval --step {max(earlier)}` reads the one before it" if earlier else ""
            raise ValueError(
                f"cannot read the actors of the checkpoint at {path.parent}: it is damaged or was written by another"
                f" config ({type(error).__name__}: {str(error)[:300]}){hint}"
            ) from error
        if [np.shape(x) for x in jax.tree.leaves(restored["actor"])] != [np.shape(x) for x in jax.tree.leaves(like)]:
            raise ValueError(f"the actors of the checkpoint at {path.parent} do not match this config's")
        return restored["actor"], step

    def wait(self) -> None:
        """Returns once every save started is on disk."""
        self.manager.wait_until_finished()

    def close(self) -> None:
        """Waits for the saves in flight, then stops orbax's threads; closing again does nothing."""
        if not self.closed:
            self.closed = True
            self.manager.wait_until_finished()
            self.manager.close()
