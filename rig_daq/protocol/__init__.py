"""The alpine-braking test protocol: request checks, phases, and the runner."""

from .alpine import AlpineTest
from .phases import MANUAL_ABORT, Phase
from .request import Limits, RequestError, TestRequest, validate
from .safety import Abort

__all__ = ["MANUAL_ABORT", "Abort", "AlpineTest", "Limits", "Phase", "RequestError", "TestRequest", "validate"]
