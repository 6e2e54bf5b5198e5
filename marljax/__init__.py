"""marljax: cooperative multi-agent reinforcement learning with learned communication, in JAX.

from marljax import TrainConfig, make_train
state, metrics = jax.jit(make_train(TrainConfig(env="cn", algo="maddpg")))(jax.random.key(0))
"""

from marljax.algorithms import ALGORITHMS
from marljax.config import TrainConfig
from marljax.train import HyperParams, TrainState, make_train, make_trainer

__version__ = "0.1.0"
__all__ = ["ALGORITHMS", "HyperParams", "TrainConfig", "TrainState", "make_train", "make_trainer"]
