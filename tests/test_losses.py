"""The learner's losses against hand computations."""

import jax.numpy as jnp
import numpy as np

from marljax import losses


def test_td_target_bootstraps_through_time_limits_not_terminal_states():
    reward = jnp.array([[1.0, 2.0], [1.0, 2.0]])
    next_q = jnp.array([[10.0, 20.0], [10.0, 20.0]])
    terminated = jnp.array([False, True])  # the first ended by the time limit, or not at all
    target = losses.td_target(reward, terminated, next_q, 0.9)
    np.testing.assert_allclose(target, [[10.0, 20.0], [1.0, 2.0]])


def test_critic_loss_is_each_agents_mean_squared_error():
    q = jnp.array([[1.0, 0.0], [3.0, 0.0]])
    target = jnp.array([[0.0, 0.0], [0.0, 2.0]])
    np.testing.assert_allclose(losses.critic_loss(q, target), [(1 + 9) / 2, (0 + 4) / 2])


def test_each_critic_sees_its_agent_acting_and_the_others_from_the_buffer():
    buffer = jnp.arange(2 * 3 * 2, dtype=jnp.float32).reshape(2, 3, 2)  # [B, N, A]
    policy = -buffer
    joint = losses.own_action_replaced(buffer, policy)  # [B, N critic, N actor, A]
    for i in range(3):
        for j in range(3):
            np.testing.assert_array_equal(joint[:, i, j], policy[:, j] if i == j else buffer[:, j])
    same = losses.same_joint_action(buffer)
    for i in range(3):
        np.testing.assert_array_equal(same[:, i], buffer)


def test_actor_loss_ascends_q_and_penalises_large_outputs():
    q = jnp.array([[1.0, 2.0], [3.0, 4.0]])
    out = jnp.ones((2, 2, 5)) * jnp.array([1.0, 2.0])[None, :, None]
    np.testing.assert_allclose(losses.actor_loss(q, out, 0.5), [-2.0 + 0.5 * 1.0, -3.0 + 0.5 * 4.0])


def test_inactive_agents_give_no_td_error_policy_gradient_or_bootstrap():
    active = jnp.array([[True, False], [True, True], [True, False]])  # agent 1 acts in the middle transition only
    q = jnp.array([[1.0, 5.0], [3.0, 2.0], [2.0, 7.0]])
    target = jnp.zeros((3, 2))
    np.testing.assert_allclose(losses.critic_loss(q, target, active), [(1 + 9 + 4) / 3, 4.0], rtol=1e-6)
    out = jnp.ones((3, 2, 5))
    np.testing.assert_allclose(losses.actor_loss(q, out, 0.0, active), [-2.0, -2.0])
    next_active = jnp.array([[True, False], [True, True], [False, False]])
    y = losses.td_target(jnp.ones((3, 2)), jnp.zeros(3, bool), jnp.full((3, 2), 10.0), 0.5, next_active)
    np.testing.assert_allclose(y, [[6.0, 1.0], [6.0, 6.0], [1.0, 1.0]])
    # Every agent inactive everywhere: zero loss, not a division by zero.
    np.testing.assert_allclose(losses.critic_loss(q, target, jnp.zeros((3, 2), bool)), [0.0, 0.0])
    # All active is the plain mean.
    np.testing.assert_allclose(losses.critic_loss(q, target, jnp.ones((3, 2), bool)), losses.critic_loss(q, target), rtol=1e-6)
