"""SISL Waterworld (thesis section 3.3.1): pursuers that capture food together and avoid poison."""

from envs.waterworld.waterworld import Waterworld, WaterworldParams, WaterworldState

__all__ = ["Waterworld", "WaterworldParams", "WaterworldState"]
