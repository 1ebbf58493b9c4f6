"""A rig.toml that points rig-daq's drivers at this simulator (`python -m plc_sim --rig-toml FILE`):
its S7 and Modbus ports, its socketcand port, its camera folder and the camera's L1/A1/A2
geometry scaled to its image size. The tests' standalone rigs are written by it too."""

from __future__ import annotations

from pathlib import Path

from drivers.config import CameraConfig

# the PLC's and the load cell's read timeout against the simulator (here and in plc_sim.harness): a
# drill that silences a wire costs it at every read, but 0.2 s was too short: on a loaded 2-core
# machine one read in the 8 h test's 28,870 missed it
WIRE_TIMEOUT_S = 0.5


def rig_toml(host: str, s7_port: int, modbus_port: int, can_port: int, camera: CameraConfig,
             plc_extra: str = "", can_extra: str = "", tail: str = "") -> str:
    """The text; ``*_extra`` add lines to those sections and ``tail`` whole sections at the end."""
    export = Path(camera.export_dir).resolve().as_posix()
    return f"""# written by python -m plc_sim: rig-daq's drivers pointed at the simulator
[plc]
host = "{host}"
port = {s7_port}
read_timeout_s = {WIRE_TIMEOUT_S}
{plc_extra}
[loadcell]
host = "{host}"
port = {modbus_port}

[can_thermocouples]
interface = "socketcand"
channel = "can0"
options = {{ host = "{host}", port = {can_port} }}
{can_extra}
[camera]
export_dir = "{export}"
line_l1 = {[list(p) for p in camera.line_l1]}
region_a1 = {list(camera.region_a1)}
region_a2 = {list(camera.region_a2)}
{tail}"""
