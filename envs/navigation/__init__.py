"""The chapter 3 navigation tasks: Cooperative Navigation and its variants."""

from envs.navigation.cooperative_navigation import (
    CooperativeNavigation,
    NavigationParams,
    NavigationState,
    PartiallyObservableCN,
)
from envs.navigation.coordination import SequentialCN, SwappingCN, SyncCN

__all__ = [
    "CooperativeNavigation",
    "NavigationParams",
    "NavigationState",
    "PartiallyObservableCN",
    "SequentialCN",
    "SwappingCN",
    "SyncCN",
]
