"""The alpine-braking test protocol: request checks, phases, and the runner."""

from .alpine import Abort, AlpineTest
from .phases import Phase
from .request import Limits, RequestError, TestRequest, validate

__all__ = ["Abort", "AlpineTest", "Limits", "Phase", "RequestError", "TestRequest", "validate"]
