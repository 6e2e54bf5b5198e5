"""From actor outputs to actions: exploration, relaxed actions for the gradients, greedy play.

Discrete actions (section 3.4.2): the actor outputs 5 logits; a Gumbel-Softmax sample
y = softmax((logits + g) / temperature), g ~ Gumbel(0, 1) (distrax), is relaxed and
differentiable. The environment executes argmax(y), a sample of the categorical
distribution, and the replay buffer stores it one-hot; the critics see one-hot (or
relaxed) 5-vectors. With `straight_through`, the relaxed action is the hard one-hot
forward and y's gradient backward.

Continuous actions: tanh of the actor output, a 2-D force in [-1, 1]; exploration adds
Ornstein-Uhlenbeck noise (x' = x - theta x + sigma eps, reset at each episode start) or
Gaussian noise, then clips.
"""

from __future__ import annotations

import dataclasses

import distrax
import jax
import jax.numpy as jnp


@dataclasses.dataclass(frozen=True)
class ActionHead:
    continuous: bool
    size: int
    temperature: float = 1.0
    straight_through: bool = False
    noise: str = "ou"
    ou_theta: float = 0.15
    ou_sigma: float = 0.3
    gaussian_sigma: float = 0.1

    @classmethod
    def from_config(cls, config, size: int, continuous: bool) -> ActionHead:
        return cls(
            continuous=continuous,
            size=size,
            temperature=config.gumbel_temperature,
            straight_through=config.straight_through,
            noise=config.noise,
            ou_theta=config.ou_theta,
            ou_sigma=config.ou_sigma,
            gaussian_sigma=config.gaussian_sigma,
        )

    def relaxed(self, key: jax.Array, out: jax.Array) -> jax.Array:
        """Differentiable action vectors `[..., size]`: of the policy gradient and the targets."""
        if self.continuous:
            return jnp.tanh(out)
        soft = jax.nn.softmax(distrax.Gumbel(loc=out, scale=1.0).sample(seed=key) / self.temperature)
        if not self.straight_through:
            return soft
        hard = jax.nn.one_hot(jnp.argmax(soft, axis=-1), self.size, dtype=soft.dtype)
        return hard + soft - jax.lax.stop_gradient(soft)

    def explore(self, key: jax.Array, out: jax.Array, noise: jax.Array) -> tuple[jax.Array, jax.Array]:
        """(executed action vectors, next noise state) while collecting."""
        if not self.continuous:
            sample = jnp.argmax(distrax.Gumbel(loc=out, scale=1.0).sample(seed=key), axis=-1)
            return jax.nn.one_hot(sample, self.size, dtype=out.dtype), noise
        eps = jax.random.normal(key, out.shape, out.dtype)
        if self.noise == "ou":
            noise = noise - self.ou_theta * noise + self.ou_sigma * eps
        else:
            noise = self.gaussian_sigma * eps
        return jnp.clip(jnp.tanh(out) + noise, -1.0, 1.0), noise

    def expected(self, out: jax.Array) -> jax.Array:
        """Deterministic, differentiable action vectors: the categorical probabilities (the
        mean of the one-hot action executed) or the force. What an agent predicts of actions
        (Intention Sharing's models)."""
        return jnp.tanh(out) if self.continuous else jax.nn.softmax(out, axis=-1)

    def greedy(self, out: jax.Array) -> jax.Array:
        """Action vectors of the deterministic policy (evaluation)."""
        if self.continuous:
            return jnp.tanh(out)
        return jax.nn.one_hot(jnp.argmax(out, axis=-1), self.size, dtype=out.dtype)

    def to_env(self, vectors: jax.Array) -> jax.Array:
        """What the environment takes: action indices, or the force vectors themselves."""
        return vectors if self.continuous else jnp.argmax(vectors, axis=-1).astype(jnp.int32)
