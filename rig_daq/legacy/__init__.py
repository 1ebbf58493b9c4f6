"""Tests recorded by the old rig (LabVIEW thermocouple logs, FLIR Tools images, the PLC GUI's CSV)
brought in as run folders: `rig-daq import`."""
