"""Run the simulated rig on its own: `python -m plc_sim --wheel dual-steel --speed 60 …`.

The S7 server, the Modbus server and the camera export folder are reachable from other
processes (point `rig-daq` at them with a rig.toml); CAN frames go to the python-can bus named
by --can-interface/--can-channel (the default virtual bus only reaches this process; with
`--can-interface socketcand --can-channel PORT` they are served over loopback TCP). At
`--speed N` the plant runs N times faster than real time while a service pointed at it keeps
real time: its phases take their real length, the temperatures move N times faster, and the
PLC's heartbeat watchdog counts real seconds, as beside a real rig. `python -m plc_sim synth …`
writes a run folder from a plant alone (plc_sim.synth).
"""

from __future__ import annotations

import argparse
import dataclasses
import signal
import sys
import threading
from pathlib import Path

from drivers.config import CameraConfig, LoadCellConfig, PlcConfig, WireConfig
from rig_daq.thermal import DEFAULT_AMBIENT_C, all_wheels

from .clock import ScaledClock
from .plant import PLANTS, check_seed
from .rig import SimOptions, SimulatedRig, scaled_camera
from .rig_toml import rig_toml


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["synth"]:
        from .synth import main as synth

        return synth(argv[1:])
    parser = argparse.ArgumentParser(prog="python -m plc_sim", description="the simulated brake test rig",
                                     epilog="python -m plc_sim synth --help: a run folder from a plant alone")
    parser.add_argument("--wheel", choices=all_wheels(), default="dual-steel")
    parser.add_argument("--dof", type=int, choices=(4, 5), default=4)
    parser.add_argument("--plant", choices=PLANTS, default="lumped",
                        help="the wheel's thermal physics: the lumped model (default) or the physical plant")
    parser.add_argument("--nominal", action="store_true", help="the physical plant's lab without drift or variation")
    parser.add_argument("--ambient", type=float, default=DEFAULT_AMBIENT_C, metavar="C")
    parser.add_argument("--bind", default="127.0.0.1", metavar="ADDRESS",
                        help="address the S7 and Modbus servers listen on (default loopback only)")
    parser.add_argument("--s7-port", type=int, default=10102)
    parser.add_argument("--modbus-port", type=int, default=15020)
    parser.add_argument("--export-dir", default="camera", metavar="DIR")
    parser.add_argument("--camera-size", default="640x480", metavar="WxH")
    parser.add_argument("--can-interface", default="virtual",
                        help="python-can interface, or socketcand to serve frames on TCP port --can-channel")
    parser.add_argument("--can-channel", default="rig")
    parser.add_argument("--speed", type=float, default=1.0, help="times real time (default 1)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--status-every", type=float, default=10.0, metavar="S", help="real seconds between lines")
    parser.add_argument("--rig-toml", metavar="FILE", help="write a rig.toml pointing rig-daq at this simulator "
                                                          "(needs --can-interface socketcand)")
    args = parser.parse_args(argv)
    try:
        width, height = (int(v) for v in args.camera_size.lower().split("x"))
    except ValueError:
        parser.error(f"--camera-size must look like 640x480, got {args.camera_size!r}")
    if args.speed <= 0:
        parser.error("--speed must be > 0")
    if args.rig_toml and args.can_interface != "socketcand":
        parser.error("--rig-toml: another process reaches the CAN frames over socketcand only: add "
                     "--can-interface socketcand --can-channel PORT")
    if args.can_interface == "socketcand" and not args.can_channel.isdigit():
        parser.error(f"--can-channel is the TCP port of socketcand, got {args.can_channel!r}")
    camera = scaled_camera(CameraConfig(export_dir=args.export_dir), width, height)
    config = WireConfig(plc=PlcConfig(host=args.bind, port=args.s7_port),
                       loadcell=LoadCellConfig(host=args.bind, port=args.modbus_port),
                       camera=camera)
    if args.plant == "physical" and args.dof != 4:
        parser.error("--dof chooses the lumped plant's model; the physical plant has bodies of its own")
    if args.nominal and args.plant != "physical":
        parser.error("--nominal: use it with --plant physical")
    try:
        check_seed(args.seed)
    except ValueError as exc:
        parser.error(f"--seed: {exc}")
    options = SimOptions(wheel=args.wheel, dof=args.dof, ambient_c=args.ambient, seed=args.seed,
                         plant=args.plant, nominal=args.nominal,
                         camera_size=(width, height), can_interface=args.can_interface, can_channel=args.can_channel)
    try:
        rig = SimulatedRig(config, options)
    except (OSError, ValueError) as exc:
        print(f"plc_sim: error: {exc}", file=sys.stderr)
        return 1
    rig.plc.watchdog_scale = args.speed   # the heartbeat comes on the service's real clock
    clock = ScaledClock(rig, args.speed).start()
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    print(f"plc_sim: {args.wheel} rig ({args.plant} plant) at {args.speed:g}× real time — "
          f"S7 on 127.0.0.1:{args.s7_port}, Modbus on 127.0.0.1:{args.modbus_port}, exports in {args.export_dir}, "
          f"CAN {args.can_interface}:{args.can_channel}. Ctrl-C stops.", flush=True)
    print(f"plc_sim: camera geometry {dataclasses.asdict(camera)}", flush=True)
    if args.rig_toml:
        host = "127.0.0.1" if args.bind in ("0.0.0.0", "::") else args.bind
        Path(args.rig_toml).write_text(rig_toml(host, args.s7_port, args.modbus_port, int(args.can_channel), camera))
        print(f"plc_sim: wrote {args.rig_toml}: rig-daq check --config {args.rig_toml}; rig-daq run --config "
              f"{args.rig_toml} …", flush=True)
    try:
        while not done.wait(args.status_every):
            p = rig.plant
            print(f"t={rig.t_s / 3600:6.2f} h  speed {p.speed_kmh:5.1f} km/h  force {p.axle_force_n:7.0f} N  "
                  f"power {p.driving_power_w:6.0f} W  brake {p.braking_power_w:6.0f} W  "
                  f"shoe {p.temperature('shoe'):6.1f} °C  tyre {p.temperature('tyre'):5.1f} °C"
                  f"{'  SAFE STATE' if rig.plc.safe_state else ''}", flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        clock.stop()
        rig.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
