"""The particle physics against hand computations (env-notes section 1)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs.core import particles

PHYSICS = particles.PhysicsParams()


def test_discrete_actions_follow_the_mpe_mapping():
    force = particles.action_force(jnp.arange(5), PHYSICS.accel, continuous=False)
    np.testing.assert_array_equal(force, 5.0 * np.array([[0, 0], [-1, 0], [1, 0], [0, -1], [0, 1]]))


def test_continuous_actions_are_clipped_forces():
    force = particles.action_force(jnp.array([[0.5, -3.0]]), PHYSICS.accel, continuous=True)
    np.testing.assert_allclose(force, [[2.5, -5.0]])


def test_contact_force_is_the_softplus_penetration_along_the_centre_line():
    pos = jnp.array([[0.0, 0.0], [0.2, 0.1]])
    radius = 0.15
    force = particles.contact_force(pos, radius, PHYSICS)
    delta = np.array([-0.2, -0.1])
    dist = np.linalg.norm(delta)
    k = PHYSICS.contact_margin
    expected = PHYSICS.contact_force * k * np.logaddexp(0, -(dist - 2 * radius) / k) * delta / dist
    np.testing.assert_allclose(force[0], expected, rtol=1e-5)
    np.testing.assert_allclose(force[1], -expected, rtol=1e-5)


def test_contact_forces_cancel_and_vanish_when_apart():
    pos = jax.random.uniform(jax.random.key(0), (6, 2), minval=-0.3, maxval=0.3)
    force = particles.contact_force(pos, 0.15, PHYSICS)
    np.testing.assert_allclose(jnp.sum(force, axis=0), 0.0, atol=1e-4)
    assert float(jnp.abs(force).max()) > 1.0
    apart = particles.contact_force(jnp.array([[0.0, 0.0], [1.0, 0.0]]), 0.15, PHYSICS)
    np.testing.assert_allclose(apart, 0.0, atol=1e-12)


def test_coincident_particles_get_no_force_instead_of_nan():
    force = particles.contact_force(jnp.zeros((2, 2)), 0.15, PHYSICS)
    np.testing.assert_array_equal(force, 0.0)


def test_position_moves_with_the_old_velocity_then_velocity_is_damped():
    pos, vel = particles.integrate(jnp.array([[0.0, 0.0]]), jnp.array([[1.0, 0.0]]), jnp.array([[0.0, 2.0]]), PHYSICS)
    np.testing.assert_allclose(pos, [[0.1, 0.0]])
    np.testing.assert_allclose(vel, [[0.75, 0.2]])


def test_terminal_speed_under_a_held_action_is_two():
    pos, vel = jnp.zeros((1, 2)), jnp.zeros((1, 2))
    for _ in range(200):
        pos, vel = particles.world_step(pos, vel, jnp.array([2]), 0.15, PHYSICS, continuous=False)
    np.testing.assert_allclose(vel, [[2.0, 0.0]], rtol=1e-4)


@pytest.mark.parametrize("continuous", [False, True])
def test_a_trailing_batch_steps_like_separate_environments(continuous):
    key_pos, key_act = jax.random.split(jax.random.key(1))
    pos = jax.random.uniform(key_pos, (4, 2, 7), minval=-0.4, maxval=0.4)
    vel = jnp.zeros_like(pos)
    shape = (4, 2, 7) if continuous else (4, 7)
    actions = jax.random.uniform(key_act, shape, minval=-1, maxval=1) if continuous else jax.random.randint(key_act, shape, 0, 5)
    batched = particles.world_step(pos, vel, actions, 0.15, PHYSICS, continuous)
    for b in range(7):
        single = particles.world_step(pos[..., b], vel[..., b], actions[..., b], 0.15, PHYSICS, continuous)
        for got, want in zip(batched, single):
            np.testing.assert_allclose(got[..., b], want, rtol=1e-6, atol=1e-6)
