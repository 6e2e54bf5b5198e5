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

from pathlib import Path
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp


def _is_key(x: Any) -> bool:
    return hasattr(x, "dtype") and jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key)


def _savable(tree: Any) -> Any:
    """Typed PRNG keys as their raw data, which orbax can write."""
    return jax.tree.map(lambda x: jax.random.key_data(x) if _is_key(x) else x, tree)


def _restored(tree: Any, like: Any) -> Any:
    def rewrap(x, ref):
        return jax.random.wrap_key_data(x, impl=jax.random.key_impl(ref)) if _is_key(ref) else x

    return jax.tree.map(rewrap, tree, like)


class Checkpointer:
    """Saves and restores train states under `directory`, keeping the newest `keep`."""

    def __init__(self, directory: str | Path, keep: int = 2):
        self.directory = Path(directory).absolute()
        options = ocp.CheckpointManagerOptions(max_to_keep=keep, create=True)
        self.manager = ocp.CheckpointManager(self.directory, options=options)

    def latest_step(self) -> int | None:
        return self.manager.latest_step()

    def save(self, step: int, state: Any) -> None:
        """Starts writing `state` as `step`; returns once the arrays are copied off the
        device (training goes on while the files are written; `close` waits for them)."""
        self.manager.save(step, args=ocp.args.StandardSave(_savable(state)))

    def restore(self, like: Any, step: int | None = None) -> tuple[Any, int]:
        """The state at `step` (default: the latest), shaped and placed like `like`."""
        step = self.latest_step() if step is None else step
        if step is None:
            raise ValueError(f"no checkpoint in {self.directory}")
        abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, _savable(like))
        try:
            restored = self.manager.restore(step, args=ocp.args.StandardRestore(abstract))
        except Exception as error:  # orbax raises many kinds; all mean the same to the user
            raise ValueError(
                f"cannot read the checkpoint at {self.directory / str(step)}: it is damaged or was written by another"
                f" config ({type(error).__name__}: {str(error)[:300]})"
            ) from error
        shapes = [np.shape(x) for x in jax.tree.leaves(restored)]
        expected = [np.shape(x) for x in jax.tree.leaves(abstract)]
        if shapes != expected:
            raise ValueError(f"the checkpoint at {self.directory / str(step)} does not match this config's train state")
        return _restored(restored, like), step

    def close(self) -> None:
        self.manager.wait_until_finished()
        self.manager.close()
