"""Shared fixtures: free loopback ports and the simulator's servers."""

import pytest

from plc_sim.harness import free_port


@pytest.fixture
def port() -> int:
    return free_port()


class StepClock:
    """Our Clock protocol (drivers.clock), advanced by hand."""

    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def sleep(self, dt_s: float) -> None:
        self.t += dt_s


def standalone_rig_toml(path, s7, modbus, can_port, export_dir, plc="", can="", tail=""):
    """A rig.toml pointing the drivers at `python -m plc_sim` (160×120 camera, socketcand CAN);
    ``plc`` and ``can`` add lines to those sections, ``tail`` whole sections at the end."""
    from drivers.config import CameraConfig
    from plc_sim.rig import scaled_camera

    cam = scaled_camera(CameraConfig(export_dir=str(export_dir)), 160, 120)
    path.write_text(f"""[plc]
host = "127.0.0.1"
port = {s7}
read_timeout_s = 0.5
{plc}
[loadcell]
host = "127.0.0.1"
port = {modbus}
[can_thermocouples]
interface = "socketcand"
channel = "can0"
options = {{ host = "127.0.0.1", port = {can_port} }}
{can}
[camera]
export_dir = "{export_dir}"
line_l1 = {[list(p) for p in cam.line_l1]}
region_a1 = {list(cam.region_a1)}
region_a2 = {list(cam.region_a2)}
{tail}""")
    return path
