"""marljax: cooperative multi-agent reinforcement learning with learned communication, in JAX."""

__version__ = "0.1.0"
