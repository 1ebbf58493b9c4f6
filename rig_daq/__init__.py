"""rig-daq: control and data acquisition for a rolling-road brake test rig."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("rig-daq")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0+unknown"
