"""Client side of the rig's wire protocols (S7, thermocouples, camera, load cell)."""
