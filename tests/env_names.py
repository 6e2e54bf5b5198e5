"""The environments the generic tests (API, rendering, scripted policies) run on: every
registered one. Five of the six drone conditions differ from `drones_normal` only in their
default params, so they run in make test-slow; tests/test_drones.py runs all six conditions
in one program and each of their rules on hand-built states."""

import pytest

import envs

SAME_CODE_AS_ANOTHER = ("drones_partial", "drones_wind", "drones_low_battery", "drones_moving", "drones_extreme")

#: One pytest param per registered environment, those of `SAME_CODE_AS_ANOTHER` slow.
NAMES = [pytest.param(name, marks=pytest.mark.slow if name in SAME_CODE_AS_ANOTHER else ()) for name in envs.names()]
