"""The navigation tasks: Cooperative Navigation and its chapter 3 variants, and chapter 4's Navigation Control."""

from envs.navigation.cooperative_navigation import (
    CooperativeNavigation,
    NavigationParams,
    NavigationState,
    PartiallyObservableCN,
)
from envs.navigation.coordination import SequentialCN, SwappingCN, SyncCN
from envs.navigation.navigation_control import NavigationControl

__all__ = [
    "CooperativeNavigation",
    "NavigationControl",
    "NavigationParams",
    "NavigationState",
    "PartiallyObservableCN",
    "SequentialCN",
    "SwappingCN",
    "SyncCN",
]
