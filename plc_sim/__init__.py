"""Software PLC and rig simulator: the far side of the drivers' wires."""
