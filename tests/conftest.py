"""Shared fixtures: free loopback ports and the simulator's servers."""

import pytest

from plc_sim.harness import free_port


@pytest.fixture
def port() -> int:
    return free_port()


class StepClock:
    """Our Clock protocol (drivers.clock), advanced by hand."""

    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def sleep(self, dt_s: float) -> None:
        self.t += dt_s
