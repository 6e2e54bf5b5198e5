"""The chapter 4 swarm tasks: Formation, Line and Dynamic Pack Control."""

from envs.swarm.control import (
    FormationControl,
    FormationParams,
    LineControl,
    LineParams,
    PackControl,
    PackParams,
    SwarmState,
)

__all__ = ["FormationControl", "FormationParams", "LineControl", "LineParams", "PackControl", "PackParams", "SwarmState"]
