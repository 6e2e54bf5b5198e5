"""`make(name, **overrides)` and `names()`: every environment by name."""

from __future__ import annotations

import dataclasses
from typing import Any

from envs.core.environment import Environment
from envs.core.wrappers import AutoReset
from envs.drones import CONDITIONS as DRONE_CONDITIONS
from envs.navigation import CooperativeNavigation, PartiallyObservableCN, SequentialCN, SwappingCN, SyncCN
from envs.navigation.navigation_control import NavigationControl
from envs.swarm import FormationControl, LineControl, PackControl
from envs.waterworld import Waterworld

_REGISTRY: dict[str, type[Environment]] = {
    cls.name: cls
    for cls in (
        *(CooperativeNavigation, PartiallyObservableCN, SyncCN, SequentialCN, SwappingCN, Waterworld),
        *(NavigationControl, FormationControl, LineControl, PackControl),  # chapter 4
        *DRONE_CONDITIONS,  # chapter 5
    )
}


def names() -> tuple[str, ...]:
    """The registered environment names."""
    return tuple(_REGISTRY)


def _param_paths(params_type: type) -> dict[str, str]:
    """Overridable parameter names, nested dataclasses flattened: name -> dotted path."""
    paths = {}
    for field in dataclasses.fields(params_type):
        if dataclasses.is_dataclass(field.default):
            paths.update({name: f"{field.name}.{path}" for name, path in _param_paths(type(field.default)).items()})
        else:
            paths[field.name] = field.name
    return paths


def _replace(params: Any, path: str, value: Any) -> Any:
    head, _, rest = path.partition(".")
    if rest:
        value = _replace(getattr(params, head), rest, value)
    return params.replace(**{head: value})


def make(name: str, auto_reset: bool = True, preset: str | None = None, **overrides: Any) -> Environment | AutoReset:
    """The environment `name`, with `overrides` of its configuration and default params.

    Configuration fields (`n_agents`, `continuous`) decide shapes; every other override
    sets a field of the environment's default params (physics included, e.g. `dt`).
    `preset` names a team size of the environment's `presets` (e.g. "scalable"), in place
    of `n_agents`. Values are checked here, with a message that says what is allowed.
    With `auto_reset` (the default) `step` starts a new episode where one ends.
    """
    if name not in _REGISTRY:
        raise ValueError(f"unknown environment {name!r}; available: {', '.join(names())}")
    if not isinstance(auto_reset, bool):
        raise ValueError(f"auto_reset must be True or False, got {auto_reset!r}")
    cls = _REGISTRY[name]
    if preset is not None:
        overrides = {**overrides, "n_agents": _preset_agents(cls, preset, overrides)}
    config = {f.name for f in dataclasses.fields(cls)} - {"params"}
    paths = _param_paths(cls.params_type)
    unknown = set(overrides) - config - set(paths)
    if unknown:
        allowed = ", ".join(sorted(config) + sorted(paths))
        raise ValueError(f"{name}: unknown setting(s) {', '.join(sorted(unknown))}; allowed: {allowed}")
    params = cls.params_type(**cls.param_defaults)
    for key, value in overrides.items():
        if key in paths:
            params = _replace(params, paths[key], value)
    env = cls(**{k: v for k, v in overrides.items() if k in config}, params=params)
    return AutoReset(env) if auto_reset else env


def _preset_agents(cls: type[Environment], preset: Any, overrides: dict) -> int:
    """The team size of `cls`'s preset `preset`."""
    if not cls.presets:
        raise ValueError(f"{cls.name} has no presets; set n_agents instead")
    if not isinstance(preset, str) or preset not in cls.presets:
        allowed = ", ".join(f"{key} ({n} agents)" for key, n in cls.presets.items())
        raise ValueError(f"{cls.name}: unknown preset {preset!r}; allowed: {allowed}")
    if "n_agents" in overrides:
        n_agents = cls.presets[preset]
        raise ValueError(f"{cls.name}: give either preset or n_agents, not both (preset {preset!r} is {n_agents} agents)")
    return cls.presets[preset]
