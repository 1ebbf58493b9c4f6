"""The alpine-braking test protocol: request checks, phases, and the runner."""

from .alpine import AlpineTest
from .phases import Phase
from .request import Limits, RequestError, TestRequest, validate
from .safety import Abort

__all__ = ["Abort", "AlpineTest", "Limits", "Phase", "RequestError", "TestRequest", "validate"]
