"""The rig's devices on one clock: drivers opened (`rig_io`), each wrapped with one face
(`devices`: describe() and read()), and the one loop that samples them (`loop`)."""

from .devices import Camera, DataDisk, Device, LoadCellDevice, Plc, Record, ThermocoupleDevice
from .loop import Acquisition
from .rig_io import RigIO, connect_rig, devices

__all__ = ["Acquisition", "Camera", "DataDisk", "Device", "LoadCellDevice", "Plc", "Record", "RigIO",
           "ThermocoupleDevice", "connect_rig", "devices"]
