"""Seed sweeps sharded over devices: two forced CPU devices, in a process of their own."""

import os
import subprocess
import sys
import textwrap

import pytest

SCRIPT = textwrap.dedent(
    """
    import dataclasses, sys, tempfile
    import jax, numpy as np
    sys.path.insert(0, "tests")
    from conftest import TINY
    from marljax.run import run
    from marljax.sweep import seed_keys
    from marljax.train import make_trainer

    assert len(jax.devices()) == 2, jax.devices()
    config = dataclasses.replace(TINY, seeds=4)
    result = run(config, tempfile.mkdtemp() + "/sharded")
    leaves = jax.tree.leaves(result.state.actor)
    assert all(len(x.sharding.device_set) == 2 for x in leaves), [x.sharding for x in leaves]
    single, _ = jax.jit(jax.vmap(make_trainer(config).train), device=jax.devices()[0])(seed_keys(0, 4))
    for a, b in zip(leaves, jax.tree.leaves(single.actor)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)
    print("sharded ok")
    """
)


@pytest.mark.slow
def test_seeds_spread_over_two_devices_and_match_one_device():
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
    result = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "sharded ok" in result.stdout
