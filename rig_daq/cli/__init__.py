"""The `rig-daq` command line."""
