"""A simulated rig on free loopback ports, with the service-side drivers connected to it."""

import uuid

import can
import pytest

from drivers.config import CameraConfig, CanThermocoupleConfig, LoadCellConfig, PlcConfig
from drivers.s7 import PlcClient
from drivers.thermocouples import CanThermocouples
from plc_sim.clock import SimClock
from plc_sim.rig import SimOptions, SimulatedRig, scaled_camera
from rig_daq.config import RigConfig
from tests.conftest import free_port


@pytest.fixture
def sim_config(tmp_path):
    return RigConfig(
        plc=PlcConfig(port=free_port(), read_timeout_s=0.5, reconnect_attempts=2, reconnect_delay_s=0.1),
        loadcell=LoadCellConfig(port=free_port(), timeout_s=0.5),
        can_thermocouples=CanThermocoupleConfig(interface="virtual", channel=f"rig-{uuid.uuid4().hex[:8]}"),
        camera=scaled_camera(CameraConfig(export_dir=str(tmp_path / "camera")), 160, 120),
    )


def make_rig(config, **options):
    opts = dict(camera_size=(160, 120), camera_raw_format="raw", can_channel=config.can_thermocouples.channel)
    opts.update(options)
    return SimulatedRig(config, SimOptions(**opts))


@pytest.fixture
def rig(sim_config):
    with make_rig(sim_config) as r:
        yield r


@pytest.fixture
def clock(rig):
    return SimClock(rig)


@pytest.fixture
def plc(rig, sim_config, clock):
    with PlcClient(sim_config.plc, clock=clock) as client:
        yield client


@pytest.fixture
def thermocouples(sim_config, clock):
    bus = can.Bus(interface="virtual", channel=sim_config.can_thermocouples.channel)
    with CanThermocouples(sim_config.can_thermocouples, bus=bus, clock=clock) as tcs:
        yield tcs
    bus.shutdown()


def run(clock, plc, seconds, beat=True, step=1.0):
    """Let simulated time pass, the service beating the heartbeat each second."""
    for _ in range(int(round(seconds / step))):
        if beat:
            plc.beat()
        clock.sleep(step)


def spin_up(clock, plc, force_n=20000.0, speed_kmh=20.0, seconds=120):
    plc.write_setpoints(speed_kmh=speed_kmh, axle_force_n=force_n, driving_power_w=0.0)
    plc.write_commands(drive_on=True, load_on=True)
    run(clock, plc, seconds)
    return plc.read_measurements()


def start_braking(clock, plc, braking_w=2500.0, seconds=300):
    free_roll = spin_up(clock, plc)["driving_power_w"]
    setpoint = free_roll + braking_w
    plc.write_setpoints(driving_power_w=setpoint)
    plc.write_commands(brake_loop_on=True)
    run(clock, plc, seconds)
    return setpoint
