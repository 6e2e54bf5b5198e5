"""marljax.networks' orthogonal initializer: orthonormal, Haar-distributed, and safe in a
vmapped program on the CPU, where jaxlib's batched QR is not (the module docstring)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marljax.networks import orthogonal


@pytest.mark.parametrize("shape", [(6, 6), (3, 5), (5, 3), (2, 3, 4)])
def test_orthogonal_has_orthonormal_columns_or_rows(shape):
    q = np.asarray(orthogonal(scale=2.0)(jax.random.key(0), shape)).reshape(-1, shape[-1]) / 2.0
    gram = q @ q.T if q.shape[0] < q.shape[1] else q.T @ q
    np.testing.assert_allclose(gram, np.eye(len(gram)), atol=1e-5)


def test_orthogonal_draws_haar_matrices():
    """Over 4,000 draws of 3 x 3: an entry's fourth moment is a uniform unit vector's,
    3 / (n (n + 2)) = 0.2 (a Gram-Schmidt without the sign convention, or a biased draw,
    moves it), and rotations and reflections are equally likely."""
    draws = np.asarray(jax.jit(jax.vmap(lambda k: orthogonal()(k, (3, 3))))(jax.random.split(jax.random.key(1), 4000)))
    assert abs(np.mean(draws[:, 0, 0] ** 4) - 0.2) < 0.015
    assert abs(np.mean(np.linalg.det(draws))) < 0.05
    assert abs(np.mean(draws)) < 0.01


def test_a_vmapped_init_of_the_lstm_algorithms_finishes():
    """ST-MARL's and CDC's networks initialised for two seeds in one `jit(vmap)`, in a
    subprocess with a time limit: with flax's LAPACK-based orthogonal init this hung for
    ever on 2 cores."""
    script = textwrap.dedent(
        """
        import jax, jax.numpy as jnp
        from marljax.config import TrainConfig
        from marljax.train import make_trainer
        for algo in ("st_marl", "cdc"):
            trainer = make_trainer(TrainConfig(env="formation_control", n_agents=3, algo=algo, total_steps=2_000,
                                               learning_starts=1_000, eval_every=1_000, batch_size=8, buffer_size=1_000,
                                               actor_hidden=(8,), critic_hidden=(8,)))
            obs = jnp.zeros((3, trainer.env.obs_dim))
            init = jax.jit(jax.vmap(lambda key: trainer.networks.init(key, obs)))
            for seed in range(3):
                jax.block_until_ready(init(jax.random.split(jax.random.key(seed), 2)))
        print("done")
        """
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=240)
    assert result.returncode == 0 and "done" in result.stdout, result.stderr[-2000:]


def test_orthogonal_refuses_a_vector_shape():
    with pytest.raises(ValueError, match="at least 2 axes"):
        orthogonal()(jax.random.key(0), (4,))


def test_orthogonal_keeps_the_dtype():
    assert orthogonal()(jax.random.key(0), (4, 4), jnp.bfloat16).dtype == jnp.bfloat16
