"""The plant's physics: published steady state, spec §2 drift, sensors, PID and the clocks."""

import numpy as np
import pytest

from drivers.camera.regions import TyreGeometry, tyre_statistics
from drivers.config import CameraConfig
from drivers.s7.dbmap import COMMANDS, MEASUREMENTS
from plc_sim.pid import Pid
from plc_sim.plant import Plant, PlantInputs, constants, driveline_slope_w_per_c, tyre_radius_m
from plc_sim.plc import SoftPlc
from plc_sim.sensors import Thermocouples, tyre_image
from plc_sim.shared import PlcMemory
from rig_daq.thermal import wheel_model, wheel_spec

HOUR = 3600.0


def rated_plant(wheel, dof=4, ambient=25.0):
    plant = Plant(wheel, dof=dof, ambient_c=ambient)
    plant.cylinder_m = constants()["rated"]["axle_force_n"] / constants()["hydraulics"]["stiffness_n_per_m"]
    plant.speed_kmh = constants()["rated"]["speed_kmh"]
    return plant, PlantInputs(drive_on=True, speed_setpoint_kmh=plant.speed_kmh)


@pytest.mark.parametrize("wheel", ["dual-steel", "single-aluminium", "dual-cfrp"])
def test_plant_at_constant_braking_power_reaches_the_published_steady_state(wheel):
    plant, inputs = rated_plant(wheel)
    plant.brake_override_w = 2500.0
    for _ in range(int(60 * HOUR / 10)):
        plant.step(10.0, inputs)
    expected = wheel_model(wheel).steady_state(2500.0)["temperature_c"]
    for body, value in expected.items():
        assert plant.temperature(body) == pytest.approx(value, abs=0.01), body


def test_tyre_hysteresis_grows_with_load():
    light, inputs = rated_plant("dual-steel")
    heavy, _ = rated_plant("dual-steel")
    light.cylinder_m /= 2
    for _ in range(int(30 * HOUR / 30)):
        light.step(30.0, inputs)
        heavy.step(30.0, inputs)
    assert heavy.temperature("tyre") > light.temperature("tyre") + 3
    assert heavy.free_roll_power_w() > light.free_roll_power_w()


def test_driveline_slope_is_derived_from_spec2():
    slope = driveline_slope_w_per_c("dual-steel")
    drift = wheel_spec("dual-steel").braking_power_w
    assert 5 < slope < 50 and drift["at_4h"] > drift["start"]
    assert driveline_slope_w_per_c("dual-cfrp") == pytest.approx(
        (slope + driveline_slope_w_per_c("dual-aluminium")) / 2)


def test_tyre_radius_from_size():
    assert tyre_radius_m("315/80 R22.5") == pytest.approx((22.5 * 25.4 / 2 + 315 * 0.8) / 1000)
    with pytest.raises(ValueError, match="ETRTO"):
        tyre_radius_m("big")


def test_friction_fades_above_120c():
    plant, _ = rated_plant("dual-steel")
    assert plant.friction_ratio() == 1.0
    plant.temperatures_c[1] = 300.0
    assert plant.friction_ratio() == pytest.approx(1 - 0.0015 * 180)


def test_braking_power_drifts_up_under_constant_driving_power_as_in_spec2():
    """The protocol on the soft PLC (no sockets): the free roll's end (the wheel at its free-roll steady
    state, then a quarter of an hour of free roll), then 4 h at free-roll + 2.5 kW."""
    memory = PlcMemory()   # the DBs alone: no server
    plant = Plant("dual-steel", warm=True)
    plc = SoftPlc(memory, plant, np.random.default_rng(1))
    memory.write(COMMANDS, {"speed_setpoint_kmh": 20.0, "force_setpoint_n": 20000.0, "drive_on": True,
                            "load_on": True})
    dt, beat = 0.2, 0

    def run(seconds):
        nonlocal beat
        powers = []
        for k in range(int(round(seconds / dt))):
            if k % 5 == 0:
                beat += 1
                memory.write(COMMANDS, {"heartbeat": beat})
            plc.scan(dt)
            powers.append(plant.braking_power_w)
        return np.array(powers)

    run(0.15 * HOUR)
    free = []
    for _ in range(60):
        run(6.0)
        free.append(memory.read(MEASUREMENTS)["driving_power_w"])
    memory.write(COMMANDS, {"power_setpoint_w": float(np.mean(free)) + 2500.0, "brake_loop_on": True})
    braking = run(4 * HOUR)
    per_minute = braking[: len(braking) // 300 * 300].reshape(-1, 300).mean(axis=1)
    start, end = per_minute[1:6].mean(), per_minute[-5:].mean()
    drift = wheel_spec("dual-steel").braking_power_w
    assert start == pytest.approx(2500.0, abs=40.0)
    assert end - start == pytest.approx(drift["at_4h"] - drift["start"], rel=0.25)
    assert np.all(np.diff(per_minute[5:]) > -15)            # upward, minute by minute, within noise


def test_beam_thermocouple_follows_the_spec4_weighting():
    plant, inputs = rated_plant("dual-steel")
    plant.brake_override_w = 3000.0
    for _ in range(100):
        plant.step(60.0, inputs)
    sensors = Thermocouples(np.random.default_rng(0))
    measured = sensors.true_c(plant)["beam"]
    assert 0.2 * measured + 0.8 * 25.0 == pytest.approx(plant.temperature("beam"))
    readings = [sensors.read_c(plant)["shoe"] - plant.temperature("shoe") for _ in range(2000)]
    assert abs(np.mean(readings)) <= 2.2 and 0.03 < np.std(readings) < 0.08


def test_five_dof_plant_brakes_through_the_virtual_node():
    plant, inputs = rated_plant("dual-steel", dof=5)
    plant.brake_override_w = 2500.0
    for _ in range(60):
        plant.step(60.0, inputs)
    assert plant.temperature("virtual") > plant.temperature("shoe") > plant.temperature("beam")


def test_tyre_image_means_are_exact_with_noise():
    geometry = TyreGeometry.from_config(CameraConfig())
    targets = {"tyre_avg_c": 47.3, "tyre_max_c": 71.9, "rim_c": 84.2}
    img = tyre_image((480, 640), geometry, targets, 22.0, np.random.default_rng(2), 0.5)
    stats = tyre_statistics(img, geometry)
    for key, value in targets.items():
        assert stats[key] == pytest.approx(value, abs=1e-9)
    assert img.std() > 1


def test_tyre_image_refuses_overlapping_geometry():
    bad = TyreGeometry(((320, 300), (320, 460)), (280, 300, 80, 24), (280, 290, 80, 24))
    with pytest.raises(ValueError, match="overlap"):
        tyre_image((480, 640), bad, {"tyre_avg_c": 1, "tyre_max_c": 1, "rim_c": 1}, 20.0)


def test_pid_anti_windup_and_bumpless_start():
    pid = Pid(kp=0.1, ki=1.0, out_min=0.0, out_max=2.0)
    for _ in range(1000):
        out = pid.update(100.0, 0.1)                  # far beyond the limit
    assert out == 2.0 and pid.saturated and pid.integral <= 2.0
    assert pid.update(-1.0, 0.1) < 2.0                # comes off the limit at once
    pid.reset(output=1.2, error=3.0)
    assert pid.update(3.0, 0.1) == pytest.approx(1.2 + 1.0 * 3.0 * 0.1)
