"""The training configuration: one frozen dataclass, checked before anything compiles.

Defaults follow the thesis (sections 3.4.2 and 4.3.2): Adam with learning rates 1e-3
(critic) and 1e-4 (policy), discount 0.95, a replay buffer of 10^6 transitions,
batches of 1,024, one update round every 100 collected samples, soft target updates
with tau 0.01, Ornstein-Uhlenbeck noise (theta 0.15,
sigma 0.3) for continuous actions and Gumbel-Softmax for discrete ones, and the
chapter 3 networks: MADDPG actors of two hidden layers (512, 256), critics of three
(1024, 512, 256), and MD-MADDPG's encoder of one layer (512), action selector of one
(256) and M = H = E = 200. The thesis schedule is 60,000 episodes of 100 steps.
Each algorithm's own settings are a nested dataclass named after it (`config.md_maddpg`,
`config.commnet`, `config.maac`, `config.cdc`, `config.when2com`, `config.tarmac`,
`config.st_marl`, `config.intention_sharing`), checked by the algorithm and only when it runs; on the
command line they keep their plain names (`--memory-size 32`), shown in a group per
algorithm. `config.replace(memory_size=32)` routes a setting to its group, and
`TrainConfig.from_dict` reads config.json records of either layout (the flat one of runs
written before the groups existed).
Clipping gradient norms at 0.5 is the project's choice: neither section mentions
clipping, and openai/maddpg clips them at 0.5.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import types
import typing
from typing import Any, Literal

import numpy as np

import envs
from envs.core.environment import is_integer
from marljax.algorithms.cdc import CDCSettings
from marljax.algorithms.commnet import CommNetSettings
from marljax.algorithms.common import NoSettings
from marljax.algorithms.intention_sharing import IntentionSharingSettings
from marljax.algorithms.maac import MAACSettings
from marljax.algorithms.memory import MemorySettings
from marljax.algorithms.st_marl import STMARLSettings
from marljax.algorithms.tarmac import TarMACSettings
from marljax.algorithms.when2com import When2ComSettings


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """A training run of one off-policy actor-critic learner (one seed; `seeds` for a sweep)."""

    env: str = "cn"
    """Environment name (`marljax list` shows them)."""
    algo: str = "maddpg"
    """Algorithm name (`marljax list` shows them)."""
    n_agents: int | None = None
    """Number of agents; None keeps the environment's default."""
    episode_length: int | None = None
    """Steps per episode; None keeps the environment's default (100 for chapter 3)."""
    continuous: bool | None = None
    """Continuous 2-D force actions instead of the 5 discrete MPE actions; None keeps the
    environment's default (discrete, except Waterworld: continuous only)."""

    seed: int = 0
    """Seed of the first run; a sweep uses seed, seed + seed_stride, seed + 2 seed_stride, ..."""
    seed_stride: int = 1
    """Step between a sweep's seeds: 1 gives seed, seed + 1, ...; chapter 4's seeds
    1, 2001, 4001, 6001, 8001 are seed 1, seeds 5, seed_stride 2000."""
    seeds: int = 1
    """Number of seeds, trained together as one vmapped program (no fixed maximum: their replay
    buffers must fit in the memory available, which is checked before compiling)."""
    total_steps: int = 6_000_000
    """Environment transitions collected in all (60,000 episodes of 100 steps)."""
    n_envs: int = 10
    """Environments stepped in parallel while collecting."""
    learning_starts: int = 60_000
    """Transitions collected before the first update round: the first evaluation period."""
    buffer_size: int = 1_000_000
    """Replay buffer capacity, in transitions."""
    batch_size: int = 1024
    """Transitions per sampled minibatch."""
    update_every: int = 100
    """Transitions collected between update rounds."""
    updates_per_round: int = 1
    """Update rounds run back to back after each collection of updates_per_round x
    update_every transitions (the same update-to-data ratio, in chunks). 1 is the thesis's
    schedule, one round every update_every transitions; 60 with 60 environments is the
    chunked schedule of torch learners such as BenchMARL (6,000 frames, then 60 rounds)."""

    lr_actor: float = 1e-4
    """Adam learning rate of the policies."""
    lr_critic: float = 1e-3
    """Adam learning rate of the critics."""
    gamma: float = 0.95
    """Discount factor."""
    tau: float = 0.01
    """Soft target update rate."""
    grad_clip: float = 0.5
    """Global gradient norm clip, per agent's network (the project's choice: openai/maddpg's 0.5)."""
    actor_reg: float = 1e-3
    """Weight of the squared actor pre-activations in the policy loss (openai/maddpg)."""

    actor_hidden: tuple[int, ...] = (512, 256)
    """Hidden layer sizes of each actor."""
    critic_hidden: tuple[int, ...] = (1024, 512, 256)
    """Hidden layer sizes of each critic."""
    share_params: bool = False
    """One set of parameters for all agents (with a one-hot agent id input): actors and critics of
    DDPG, MADDPG, MA-MADDPG and MD-MADDPG; the critics of the methods whose actors are shared by
    design (CommNet, TarMAC, When2Com, ST-MARL, IS, CDC's MLP critic); refused for MAAC."""

    md_maddpg: MemorySettings = MemorySettings()
    """MD-MADDPG's own settings."""
    commnet: CommNetSettings = CommNetSettings()
    """CommNet's own settings."""
    maac: MAACSettings = MAACSettings()
    """MAAC's own settings."""
    cdc: CDCSettings = CDCSettings()
    """CDC's own settings (its networks' sizes among them: section 4.3.2's 64 units)."""
    tarmac: TarMACSettings = TarMACSettings()
    """TarMAC's own settings."""
    when2com: When2ComSettings = When2ComSettings()
    """When2Com's own settings."""
    st_marl: STMARLSettings = STMARLSettings()
    """ST-MARL's own settings."""
    intention_sharing: IntentionSharingSettings = IntentionSharingSettings()
    """Intention Sharing's own settings."""

    gumbel_temperature: float = 1.0
    """Temperature of the Gumbel-Softmax relaxation (discrete actions)."""
    straight_through: bool = False
    """Straight-through Gumbel-Softmax: hard one-hot forward, relaxed gradient."""
    noise: Literal["ou", "gaussian"] = "ou"
    """Exploration noise of continuous actions."""
    ou_theta: float = 0.15
    """Ornstein-Uhlenbeck mean reversion."""
    ou_sigma: float = 0.3
    """Ornstein-Uhlenbeck scale."""
    gaussian_sigma: float = 0.1
    """Standard deviation of Gaussian exploration noise."""

    eval_every: int = 60_000
    """Transitions between greedy evaluations during training (the learning curve's points)."""
    eval_episodes: int = 100
    """Episodes per evaluation during training."""
    final_eval_episodes: int = 1000
    """Episodes of the evaluation after training (the thesis tables)."""

    def __post_init__(self):
        """Lists become tuples and numpy scalars Python numbers, so that a config equals the
        one read back from its config.json; wrong types are left for `check_types`."""
        _normalise(self)

    def replace(self, **changes: Any) -> TrainConfig:
        """A copy with `changes`: fields of the config, or settings of an algorithm by their own
        name (`memory_size=32` changes `md_maddpg.memory_size`)."""
        fields = {name: changes.pop(name) for name in list(changes) if name in _hints()}
        groups: dict[str, dict] = {}
        for name, value in changes.items():
            if name not in _setting_groups():
                raise ValueError(f"TrainConfig has no field or algorithm setting {name!r}")
            groups.setdefault(_setting_groups()[name], {})[name] = value
        for group, values in groups.items():
            fields[group] = dataclasses.replace(fields.get(group, getattr(self, group)), **values)
        return dataclasses.replace(self, **fields)

    @classmethod
    def from_dict(cls, record: dict) -> TrainConfig:
        """The config of a config.json record (lists as tuples, nested or flat settings)."""
        record = dict(record)
        unknown = set(record) - set(_hints()) - set(_setting_groups())
        if unknown:
            raise ValueError(f"config.json has fields this version does not know: {', '.join(sorted(unknown))}")

        def value(x):
            return tuple(x) if isinstance(x, list) else x

        groups = {name: record.pop(name) for name in _groups() if isinstance(record.get(name), dict)}
        config = cls(**{k: value(v) for k, v in record.items() if k in _hints()})
        flat = {k: value(v) for k, v in record.items() if k not in _hints()}
        for values in groups.values():
            flat.update({k: value(v) for k, v in values.items()})
        return config.replace(**flat)

    def settings(self) -> Any:
        """The settings of this config's algorithm (`NoSettings()` for one without)."""
        return getattr(self, self.algo) if self.algo in _groups() else NoSettings()

    def env_overrides(self) -> dict:
        """The overrides this config passes to `envs.make`."""
        overrides = {} if self.continuous is None else {"continuous": self.continuous}
        if self.n_agents is not None:
            overrides["n_agents"] = self.n_agents
        if self.episode_length is not None:
            overrides["max_steps"] = self.episode_length
        return overrides

    def make_env(self) -> envs.Environment:
        return envs.make(self.env, **self.env_overrides())


@dataclasses.dataclass(frozen=True)
class Derived:
    """Sizes that follow from a config (`derive`)."""

    steps_per_collection: int  # vectorised env steps of a collection, before updates_per_round update rounds
    warmup_steps: int  # vectorised env steps before the first update
    collections_per_period: int  # collections (each followed by its update rounds) between evaluations
    n_periods: int  # evaluations during training
    total_steps: int  # transitions collected in all, as run


@functools.cache
def _hints() -> dict[str, Any]:
    return typing.get_type_hints(TrainConfig)


def _normalise(config: Any) -> None:
    """In place, on a frozen dataclass and its settings groups: see `TrainConfig.__post_init__`."""
    for name, hint in typing.get_type_hints(type(config)).items():
        value = getattr(config, name)
        if dataclasses.is_dataclass(hint) and isinstance(value, hint):
            value = dataclasses.replace(value)
            _normalise(value)
        elif isinstance(value, list | tuple) and _origin(hint) is tuple:
            value = tuple(x.item() if isinstance(x, np.generic) else x for x in value)
        elif isinstance(value, np.generic) and _test(hint)[0](value):
            value = value.item()
        object.__setattr__(config, name, value)


@functools.cache
def _groups() -> dict[str, type]:
    """Algorithm name -> the type of its settings group."""
    return {name: hint for name, hint in _hints().items() if dataclasses.is_dataclass(hint)}


@functools.cache
def _setting_groups() -> dict[str, str]:
    """Setting name -> its algorithm's group; every name belongs to one group only."""
    owner: dict[str, str] = {}
    for group, hint in _groups().items():
        for field in dataclasses.fields(hint):
            assert field.name not in owner and field.name not in _hints(), field.name
            owner[field.name] = group
    return owner


def _origin(hint: Any) -> Any:
    origin = typing.get_origin(hint)
    return typing.Union if origin is types.UnionType else origin


def _test(hint: Any) -> tuple[typing.Callable[[Any], bool], str]:
    """(does a value have this field type, what the type allows in words)."""
    origin, args = _origin(hint), typing.get_args(hint)
    if origin is typing.Union:  # X | None
        (inner,) = [a for a in args if a is not type(None)]
        test, allowed = _test(inner)
        return (lambda v: v is None or test(v)), f"{allowed} or None"
    if origin is Literal:
        return (lambda v: isinstance(v, str) and v in args), " or ".join(map(repr, args))
    if origin is tuple:
        return (lambda v: isinstance(v, tuple) and all(_is_int(x) for x in v)), "a tuple of integers"
    if hint is bool:
        return (lambda v: isinstance(v, bool | np.bool_)), "True or False"
    if hint is int:
        return _is_int, "an integer"
    if hint is float:
        return _is_finite, "a finite number"
    return (lambda v: isinstance(v, hint)), "a string" if hint is str else f"a {hint.__name__}"


def _is_int(value: Any) -> bool:
    return is_integer(value) and np.ndim(value) == 0


def _is_finite(value: Any) -> bool:
    real = isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)
    return real and math.isfinite(value)


def check_types(config: Any) -> None:
    """Every field holds its annotated type: numbers are real numbers (not bools or
    strings) and floats finite; checked before any range check. Settings groups are checked
    field by field."""
    for name, hint in typing.get_type_hints(type(config)).items():
        value = getattr(config, name)
        if dataclasses.is_dataclass(hint):
            if not isinstance(value, hint):
                raise ValueError(f"{name} must be a {hint.__name__}, got {value!r}")
            check_types(value)
            continue
        test, allowed = _test(hint)
        if not test(value):
            raise ValueError(f"{name} must be {allowed}, got {value!r}")


#: Counters and buffer indices are int32 (the train state's step counter, flashbax's indices).
INT32_MAX = 2**31 - 1


def _integer(name: str, value, minimum: int, maximum: int | None = None) -> None:
    if not is_integer(value) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if maximum is not None and value > maximum:
        raise ValueError(f"{name} must be an integer in {minimum}..{maximum} (counted in int32), got {value!r}")


def _multiple(name: str, value: int, of_name: str, of: int) -> None:
    if value % of:
        raise ValueError(f"{name} ({value}) must be a multiple of {of_name} ({of})")


def derive(config: TrainConfig) -> Derived:
    """Checks the schedule and returns its sizes: collections of `updates_per_round` x
    `update_every` transitions, each followed by `updates_per_round` update rounds, after a
    warm-up of `learning_starts`; evaluations every `eval_every`."""
    for name in ("total_steps", "n_envs", "learning_starts", "buffer_size", "batch_size", "update_every"):
        _integer(name, getattr(config, name), 1, INT32_MAX)
    for name in ("eval_every", "eval_episodes", "final_eval_episodes", "seeds"):
        _integer(name, getattr(config, name), 1)
    _integer("seed", config.seed, 0)
    _integer("seed_stride", config.seed_stride, 1)
    last_seed = config.seed + config.seed_stride * (config.seeds - 1)
    if last_seed > INT32_MAX:
        raise ValueError(f"the last seed, seed + seed_stride x (seeds - 1) = {last_seed}, must not exceed {INT32_MAX} (int32)")
    _integer("updates_per_round", config.updates_per_round, 1)
    collection = config.updates_per_round * config.update_every
    collection_name = "update_every"
    if config.updates_per_round > 1:
        collection_name = f"updates_per_round x update_every = {config.updates_per_round} x {config.update_every}"
    _multiple(collection_name, collection, "n_envs", config.n_envs)
    _multiple("learning_starts", config.learning_starts, collection_name, collection)
    _multiple("eval_every", config.eval_every, collection_name, collection)
    if config.batch_size > config.buffer_size:
        raise ValueError(f"batch_size ({config.batch_size}) must not exceed buffer_size ({config.buffer_size})")
    if config.batch_size > config.learning_starts:
        raise ValueError(
            f"learning_starts ({config.learning_starts}) must be at least batch_size ({config.batch_size}),"
            " so that the first minibatch can be drawn"
        )
    training = config.total_steps - config.learning_starts
    if training < config.eval_every:
        raise ValueError(
            f"total_steps ({config.total_steps}) must exceed learning_starts ({config.learning_starts}) by at least"
            f" eval_every ({config.eval_every})"
        )
    _multiple("total_steps - learning_starts", training, "eval_every", config.eval_every)
    return Derived(
        steps_per_collection=collection // config.n_envs,
        warmup_steps=config.learning_starts // config.n_envs,
        collections_per_period=config.eval_every // collection,
        n_periods=training // config.eval_every,
        total_steps=config.total_steps,
    )
