"""The chapter 5 drone environment and its six conditions (table 5.3)."""

from envs.drones.drones import (
    CONDITIONS,
    DroneParams,
    Drones,
    DroneState,
    ExtremeConditions,
    LowBattery,
    MovingTargets,
    PartialObservability,
    StrongWind,
)

__all__ = [
    "CONDITIONS",
    "DroneParams",
    "DroneState",
    "Drones",
    "ExtremeConditions",
    "LowBattery",
    "MovingTargets",
    "PartialObservability",
    "StrongWind",
]
