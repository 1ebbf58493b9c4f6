"""S7-1200 PLC over python-snap7: the data-block map and a typed client."""

from drivers.link import Outage

from .client import PlcClient, PlcError, PlcLink, PlcMapError, PlcUnavailable, SetpointOutOfRange
from .dbmap import BLOCKS, COMMANDS, MEASUREMENTS, PARAMETERS, DataBlock, Field

__all__ = [
    "BLOCKS", "COMMANDS", "MEASUREMENTS", "PARAMETERS", "DataBlock", "Field", "Outage", "PlcClient",
    "PlcError", "PlcLink", "PlcMapError", "PlcUnavailable", "SetpointOutOfRange",
]
