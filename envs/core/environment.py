"""The environment API: pure functions of keys, states and parameters (gymnax-style).

    obs, state = env.reset(key, params)
    obs, state, reward, done, info = env.step(key, state, actions, params)

One environment: `obs [N, obs_dim]`, `reward [N]`, `done []`, actions `[N]` (discrete)
or `[N, 2]` (continuous), `info` a dict of scalars holding the thesis metrics and
`terminated` / `truncated`, kept apart so that a learner bootstraps through a
time limit but not through a terminal state. `state` and `params` are
`flax.struct` dataclasses; what decides shapes (number of agents, action type) is a
field of the environment object, so params can be traced and vmapped over
(domain randomisation), and `jax.vmap` over keys gives independent environments.

Every array of a state, and every output, keeps its batch axes *last*
(`[N, 2, *batch]`): `reset(key, params, batch_shape=(B,))` builds B environments in
structure-of-arrays form, and `step` then advances them all at once with the batch
axis innermost, which is what XLA vectorises best on a CPU. `VecEnv` in
`envs.core.wrappers` presents such a batch with the batch axis first, as users expect.
Parameter leaves are scalars, or `[*batch]` arrays for per-environment values; either
broadcasts against trailing batch axes by the usual rules.

Every state has a `time` field of shape `[*batch]`, and every params a `max_steps`.

Optional per-agent masks in `info`. An environment MAY report, and names in its class
attribute `masks` (a learner reads it statically; `()` for every environment but the drones):

- `info["active"]`, bool `[N, *batch]` (`[B, N]` from `VecEnv`): whether each agent is
  still acting at the returned observation. An agent that became inactive (a drone that
  landed) takes no further part and gets reward 0 to the end of the episode. Every agent
  is active at reset.
- `info["visible"]`, bool `[N, E, *batch]` (`[B, N, E]` from `VecEnv`): which of the E
  entities each agent sees, for limited vision.

With `AutoReset` these masks, like `info["final_obs"]`, describe the last observation of
the episode that ended, not the first of the next; `masks_of(state)` gives the masks of
any state's own observation (what a learner reads after a reset, automatic or not). An
environment without masks reports none, and nothing else changes for it.

One template for every environment: a subclass implements `reset_env` and `step_env`
(and `validate`, `obs_dim`, `scene`); the base class's `reset` and `step` check the
arguments and then call them, and its `__post_init__` checks the configuration (the
agent count against `min_agents..max_agents`, any other counts named in `counts`, the
action kind against `action_kinds`) and the default params, so that a new environment
writes none of these checks. Discrete actions are the indices of the class attribute
`action_names` (MPE's five for the navigation tasks; a drone names its own), from which
`action_size`, `sample_actions` and the action checks follow.

Arguments are checked in Python, at trace time (nothing is added to the compiled
step): the key, the params and the state must be of this environment's types, and
actions arrays of its action shape and dtype. Values are checked only where they are
concrete: NaN or infinite continuous actions given eagerly (outside jit) are refused;
under jit they are not checked (a check would cost every step), and the learners
cannot produce them except by diverging, which their NaN check catches.
"""

from __future__ import annotations

import abc
import dataclasses
import numbers
from collections.abc import Mapping
from typing import Any, ClassVar, Literal

import jax
import jax.numpy as jnp
import numpy as np

Reduction = Literal["sum", "mean", "max", "last"]  # "last": the value at the episode's last step


@dataclasses.dataclass(frozen=True)
class Metric:
    """How a per-step `info` entry becomes an episode metric (thesis tables)."""

    reduction: Reduction
    description: str
    label: str  # its row in a results table


@dataclasses.dataclass(frozen=True)
class Circle:
    x: float
    y: float
    radius: float
    color: tuple[int, int, int]
    dashed: bool = False  # an outline only, such as a vision radius


@dataclasses.dataclass(frozen=True)
class Scene:
    """What a frame shows, in world coordinates: filled circles and dashed outlines."""

    circles: tuple[Circle, ...]
    caption: str = ""
    #: (x_min, y_min, x_max, y_max) of the square drawn under the circles: the spawn square
    #: of the navigation tasks, or the walls of a walled arena.
    square: tuple[float, float, float, float] = (-1.0, -1.0, 1.0, 1.0)
    #: The world ends at `square` (walls): the camera frames the square. Otherwise it is
    #: centred on the origin and widened until every circle fits.
    walled: bool = False
    #: A gauge strip under the picture, when either is given: an arrow (x, y) of length up
    #: to 1 (the drones' wind over its maximum), and bars of a fraction in [0, 1] and a
    #: colour each (their batteries).
    arrow: tuple[float, float] | None = None
    bars: tuple[tuple[float, tuple[int, int, int]], ...] = ()


class Environment(abc.ABC):
    """Base class. Subclasses are frozen dataclasses whose fields are the static config."""

    name: ClassVar[str]
    metrics: ClassVar[Mapping[str, Metric]]
    table_metrics: ClassVar[tuple[str, ...]]  # the rows of the thesis's results tables, after the reward
    action_kinds: ClassVar[tuple[str, ...]] = ("discrete", "continuous")  # what `continuous` may choose
    #: Why only these kinds, said when another is asked for ("" when both are allowed).
    action_kinds_reason: ClassVar[str] = ""
    #: The discrete actions in index order: discrete actions are integers in 0..len - 1.
    #: Empty for an environment whose actions are continuous only.
    action_names: ClassVar[tuple[str, ...]] = ()
    #: The optional per-agent masks this environment reports in `info` (module docstring):
    #: a subset of ("active", "visible").
    masks: ClassVar[tuple[str, ...]] = ()
    params_type: ClassVar[type]  # the params dataclass
    state_type: ClassVar[type]  # the state dataclass
    min_agents: ClassVar[int] = 1
    max_agents: ClassVar[int | None] = None  # see each environment's docstring for why
    max_agents_reason: ClassVar[str] = ""  # why, said when n_agents exceeds it
    counts: ClassVar[tuple[str, ...]] = ()  # other configuration fields that are counts >= 1
    #: Named team sizes, preset name -> n_agents (the thesis's "basic" and "scalable"
    #: versions of a task), chosen with `envs.make(name, preset=...)`; empty: none.
    presets: ClassVar[dict[str, int]] = {}
    param_defaults: ClassVar[dict] = {}  # where this environment's defaults differ from params_type's
    n_agents: int
    continuous: bool
    params: Any = None  # this instance's default params; None: the class defaults

    def __post_init__(self):
        """Checks the configuration and the default params, and stores counts as plain ints
        (they decide shapes)."""
        n_agents = check_count(self.name, "n_agents", self.n_agents, self.min_agents, self.max_agents, self.max_agents_reason)
        object.__setattr__(self, "n_agents", n_agents)
        for field in self.counts:
            object.__setattr__(self, field, check_count(self.name, field, getattr(self, field), 1))
        continuous = self.continuous
        check(isinstance(continuous, bool | np.bool_), f"{self.name}: continuous must be True or False, got {continuous!r}")
        allowed = [kind == "continuous" for kind in self.action_kinds]  # the values `continuous` may take
        check(
            bool(continuous) in allowed,
            f"{self.name}: actions are {' or '.join(self.action_kinds)} only{self.action_kinds_reason};"
            f" continuous must be {allowed[0]}, got {continuous!r}",
        )
        object.__setattr__(self, "continuous", bool(continuous))
        self.validate(self.default_params)

    @property
    def default_params(self) -> Any:
        return self.params_type(**self.param_defaults) if self.params is None else self.params

    # --- what subclasses provide -------------------------------------------------------
    @property
    @abc.abstractmethod
    def obs_dim(self) -> int: ...

    @abc.abstractmethod
    def validate(self, params: Any) -> None:
        """Raises ValueError, saying what is allowed, for out-of-range parameter values."""

    @abc.abstractmethod
    def reset_env(self, key: jax.Array, params: Any, batch_shape: tuple[int, ...]) -> tuple[jax.Array, Any]:
        """Initial observations `[N, obs_dim, *batch_shape]` and state, for checked arguments."""

    @abc.abstractmethod
    def step_env(self, key: jax.Array, state: Any, actions: jax.Array, params: Any) -> tuple:
        """One transition: (obs, state, reward, terminated, info). No time limit, no reset."""

    @abc.abstractmethod
    def scene(self, state: Any, params: Any) -> Scene:
        """What to draw for one environment's state (host arrays)."""

    # --- the API --------------------------------------------------------------------------
    @property
    def action_shape(self) -> tuple[int, ...]:
        """Shape of one environment's joint action."""
        return (self.n_agents, 2) if self.continuous else (self.n_agents,)

    @property
    def action_size(self) -> int:
        """Width of one agent's action as a learner outputs it: one logit per discrete
        action (`action_names`), or the 2 force components of a continuous action."""
        return 2 if self.continuous else len(self.action_names)

    def resolve(self, params: Any) -> Any:
        """`params`, or this instance's defaults when None."""
        if params is None:
            return self.default_params
        if not isinstance(params, self.params_type):
            raise ValueError(f"{self.name}: params must be a {self.params_type.__name__} or None, got {type(params).__name__}")
        return params

    def reset(self, key: jax.Array, params: Any = None, batch_shape: tuple[int, ...] = ()) -> tuple[jax.Array, Any]:
        """Initial observations `[N, obs_dim, *batch_shape]` and state of `batch_shape`
        environments (one for `()`)."""
        params = self.resolve(params)
        check_key(self.name, key)
        batch_shape = tuple(check_count(self.name, "a batch_shape entry", size, 1) for size in batch_shape)
        return self.reset_env(key, params, batch_shape)

    def step(self, key: jax.Array, state: Any, actions: jax.Array, params: Any = None) -> tuple:
        """Advances the environment(s) one step; done = terminated | time limit reached.
        Discrete values outside the action set are not checked under jit (MPE's act as the
        no-op)."""
        params = self.resolve(params)
        check_key(self.name, key)
        self.check_state(state)
        self.check_actions(actions, state.time.shape)
        obs, state, reward, terminated, info = self.step_env(key, state, actions, params)
        missing = [mask for mask in self.masks if mask not in info]
        check(not missing, f"{self.name}: masks names {missing}, but step_env's info has no such entry")
        truncated = (state.time >= params.max_steps) & ~terminated
        info = {**info, "terminated": terminated, "truncated": truncated}
        return obs, state, reward, terminated | truncated, info

    def masks_of(self, state: Any, params: Any = None) -> dict[str, jax.Array]:
        """The per-agent masks of the observation of `state`, as `info` reports them after a
        step: `"active"` `[N, *batch]` bool, whether each agent still acts (every agent is
        active at reset); `"visible"` `[N, E, *batch]`, which entities each agent sees. `{}`
        for an environment that reports none (`masks` is empty)."""
        return {}

    def check_state(self, state: Any) -> None:
        """A state of this environment's type (shapes are checked with the actions)."""
        if not isinstance(state, self.state_type):
            raise ValueError(
                f"{self.name}: state must be a {self.state_type.__name__} from this environment's reset,"
                f" got {type(state).__name__}"
            )

    def check_actions(self, actions: jax.Array, batch_shape: tuple[int, ...] = (), batch_first: bool = False) -> None:
        """Shapes and dtypes are static, so wrong ones fail at trace time with this message;
        concrete (eager) continuous actions must also be finite. `batch_first`: VecEnv's layout."""
        batch_shape = tuple(batch_shape)
        expected = batch_shape + self.action_shape if batch_first else self.action_shape + batch_shape
        discrete = f"integers in 0..{len(self.action_names) - 1}"
        kind = "continuous forces in [-1, 1]" if self.continuous else discrete
        what = f"{self.name}: {'VecEnv ' if batch_first else ''}actions"
        if not isinstance(actions, jax.Array | np.ndarray):
            raise ValueError(f"{what} must be an array of shape {expected} ({kind}), got {type(actions).__name__}")
        if tuple(actions.shape) != expected:
            raise ValueError(f"{what} must have shape {expected} ({kind}), got {tuple(actions.shape)}")
        if not self.continuous and not jnp.issubdtype(actions.dtype, jnp.integer):
            raise ValueError(f"{self.name}: discrete actions must be {discrete}, got dtype {actions.dtype}")
        if self.continuous and not jnp.issubdtype(actions.dtype, jnp.floating):
            raise ValueError(f"{self.name}: continuous actions must be floats in [-1, 1], got dtype {actions.dtype}")
        if self.continuous and not isinstance(actions, jax.core.Tracer) and not np.all(np.isfinite(actions)):
            raise ValueError(f"{self.name}: continuous actions must be finite, got NaN or inf")

    def sample_actions(self, key: jax.Array, batch_shape: tuple[int, ...] = ()) -> jax.Array:
        """Uniformly random actions, the random policy of the tests and benchmarks."""
        shape = self.action_shape + tuple(batch_shape)
        if self.continuous:
            return jax.random.uniform(key, shape, minval=-1.0, maxval=1.0)
        return jax.random.randint(key, shape, 0, len(self.action_names))


def check(ok: Any, message: str) -> None:
    """Raises ValueError(message) unless ok holds (everywhere, for per-environment params).
    For concrete values, outside jit."""
    if not np.all(ok):
        raise ValueError(message)


def check_key(name: str, key: Any) -> None:
    """A JAX PRNG key: typed (`jax.random.key`) or raw uint32 data (`jax.random.PRNGKey`)."""
    dtype = getattr(key, "dtype", None)
    typed = dtype is not None and jnp.issubdtype(dtype, jax.dtypes.prng_key)
    if not (typed or (dtype == jnp.uint32 and np.shape(key)[-1:] == (2,))):
        raise ValueError(f"{name}: key must be a JAX PRNG key (jax.random.key(seed)), got {type(key).__name__} {key!r:.60}")


def check_count(name: str, field: str, value: Any, minimum: int, maximum: int | None = None, why: str = "") -> int:
    """`value` as a plain int (it decides shapes) if it is an integer in minimum..maximum."""
    if maximum is None:
        allowed = f">= {minimum}"
    else:
        allowed = f"in {minimum}..{maximum}" + (f" ({why})" if why else "")
    ok = is_integer(value) and np.ndim(value) == 0 and minimum <= value and (maximum is None or value <= maximum)
    check(ok, f"{name}: {field} must be an integer {allowed}, got {value!r}")
    return int(value)


def is_integer(value: Any) -> bool:
    """An integer (Python, numpy or an integer array), not a bool."""
    if isinstance(value, bool | np.bool_):
        return False
    return isinstance(value, numbers.Integral) or (hasattr(value, "dtype") and jnp.issubdtype(value.dtype, jnp.integer))


def check_fields(name: str, params: Any) -> None:
    """Every leaf of a params dataclass is a number (or an array of numbers), integer
    fields hold integers and bool fields booleans: the type checks before the range checks."""
    for field in dataclasses.fields(params):
        value = getattr(params, field.name)
        if dataclasses.is_dataclass(value):
            check_fields(name, value)
            continue
        kind = type(field.default)
        dtype = np.dtype(getattr(value, "dtype", object))
        if kind is bool:
            ok, allowed = isinstance(value, bool | np.bool_) or dtype == np.bool_, "True or False"
        elif kind is int:
            ok, allowed = is_integer(value), "an integer"
        else:
            numeric = isinstance(value, numbers.Real) or np.issubdtype(dtype, np.number)
            ok, allowed = numeric and not isinstance(value, bool), "a number"
        check(ok, f"{name}: {field.name} must be {allowed}, got {value!r}")


def host_state(state: Any, index: int | None = None) -> Any:
    """A state as numpy arrays; `index` picks one environment of a trailing batch."""
    state = jax.device_get(state)
    if index is None:
        return jax.tree.map(np.asarray, state)
    return jax.tree.map(lambda x: np.asarray(x)[..., index], state)
