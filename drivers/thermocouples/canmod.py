"""CAN thermocouple module (modelled on the CSS Electronics CANmod.temp) via python-can + cantools.

The shipped DBC (canmod_temp.dbc) is the one definition of the frames, for this reader and the
simulator's sender. Frames are drained from the bus on each read() instead of by a Notifier
thread: a read then sees exactly what was sent before it, which keeps the simulated clock's
lockstep deterministic, and a real bus buffers far more than the 10 Hz frames between reads.
On a clock that stamps frames (the simulator in its own process) a read takes the frames
stamped up to now.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cache, cached_property
from importlib import resources
from pathlib import Path

from drivers.clock import REAL_CLOCK, Clock
from drivers.config import CANMOD_CONNECTORS, CanThermocoupleConfig
from drivers.pycan import can, cantools

from .sample import TcSample, TcStatus

# python-can's socketcand client warns at every frame split across two TCP reads, which is normal
# on a busy gateway and which it handles itself
logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)

MODULE_STATUS = {0: TcStatus.OK, 1: TcStatus.COLD_JUNCTION_ERROR, 2: TcStatus.OPEN_CIRCUIT, 3: TcStatus.OUT_OF_RANGE}
CONNECTORS = CANMOD_CONNECTORS   # the module's connectors: top-left … bottom-right on its back (drivers.config)
# The vendor's message names, the connectors each carries and its cold-junction signal.
STANDARD, HR_TOP, HR_BOTTOM = "Thermocouple", "ThermocoupleHrTop", "ThermocoupleHrBottom"
FRAMES = {STANDARD: (CONNECTORS, "CJTemp", ""), HR_TOP: (("TL", "TR"), "CJTempHRTop", "HR"),
          HR_BOTTOM: (("BL", "BR"), "CJTempHRBottom", "HR")}
SHIPPED_DBC = "canmod_temp.dbc"


@cache
def database(path: str | None = None) -> cantools.database.can.Database:
    """The module's DBC: the one shipped (the vendor's layout) or the lab's own file."""
    if path is None:
        text = resources.files("drivers.thermocouples").joinpath(SHIPPED_DBC).read_text()
    else:
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise ValueError(f"can_thermocouples.dbc: cannot read {path}: {exc.strerror or exc}") from None
    try:
        return cantools.database.load_string(text, database_format="dbc")
    except Exception as exc:   # cantools raises its parser's own errors
        raise ValueError(f"can_thermocouples.dbc {path or SHIPPED_DBC} is not a DBC file: {exc}") from None


class FrameCodec:
    """Packs and unpacks one DBC message with plain integer arithmetic.

    Built from cantools' parse of the DBC, so the DBC stays the one definition; used instead of
    Message.encode/decode on the 10 Hz path, where cantools costs ~5–10 µs a frame and an 8 h
    simulated test moves over half a million frames. Handles the layout this DBC uses: unsigned
    little-endian signals in an 8-byte frame (checked).
    """

    def __init__(self, message: cantools.database.can.Message) -> None:
        if message.length != 8 or any(s.byte_order != "little_endian" or s.is_signed for s in message.signals):
            raise ValueError(f"{message.name}: FrameCodec handles unsigned little-endian 8-byte frames only")
        self.message = message
        self.frame_id = message.frame_id
        self.signals = tuple((s.name, s.start, (1 << s.length) - 1, float(s.scale), float(s.offset))
                             for s in message.signals)   # (name, start bit, mask, scale, offset)
        self.names = tuple(name for name, *_ in self.signals)
        self._packing = tuple(signal[1:] for signal in self.signals)   # (start bit, mask, scale, offset)

    def unpack(self, data: bytes) -> list[float]:
        """The signals' physical values, in ``names``' order (the 10 Hz path: no dict)."""
        if len(data) != 8:
            raise ValueError(f"{self.message.name} needs 8 bytes, got {len(data)}")
        raw = int.from_bytes(data, "little")
        return [((raw >> start) & mask) * scale + offset for _, start, mask, scale, offset in self.signals]

    def pack(self, values: Sequence[float]) -> bytes:
        """The payload for the signals' physical values in ``names``' order, clipped to their ranges."""
        if len(values) != len(self._packing):
            raise ValueError(f"{self.message.name} has {len(self._packing)} signals, got {len(values)} values")
        raw = 0   # the simulator's 10 Hz path: the length checked once, no min() or max() call per signal
        for (start, mask, scale, offset), value in zip(self._packing, values, strict=False):
            r = round((value - offset) / scale)
            raw |= (0 if r < 0 else mask if r > mask else r) << start
        return raw.to_bytes(8, "little")

    def decode(self, data: bytes) -> dict[str, float]:
        return dict(zip(self.names, self.unpack(data), strict=True))

    def encode(self, values: Mapping[str, float]) -> bytes:
        return self.pack([values[name] for name in self.names])


@dataclass(frozen=True)
class Frame:
    """One of the module's frames at the ID configured on the module."""

    name: str
    frame_id: int
    codec: FrameCodec
    cold_junction: str
    connectors: tuple[tuple[str, str, str], ...]   # (connector, temperature signal, status signal)

    @property
    def high_resolution(self) -> bool:
        return self.name != STANDARD

    @cached_property
    def _at(self) -> tuple[int, tuple[tuple[str, int, int], ...]]:
        """Where the cold junction and each connector's (temperature, status) sit in the codec's
        signal order: decode and encode run per frame on the 10 Hz path, without a dict."""
        at = {name: i for i, name in enumerate(self.codec.names)}
        return at[self.cold_junction], tuple((c, at[temp], at[status]) for c, temp, status in self.connectors)

    def decode(self, data: bytes) -> list[tuple[str, float, int, float]]:
        """(connector, °C, module status, cold junction °C) for each connector the frame carries."""
        values = self.codec.unpack(bytes(data))
        cold_junction, connectors = self._at
        cj = values[cold_junction]
        return [(c, values[temp], int(values[status]), cj) for c, temp, status in connectors]

    def encode(self, readings: Mapping[str, tuple[float, int]], cold_junction_c: float) -> bytes:
        """The payload for ``readings`` ({connector: (°C, module status)}), clipped to the signals' ranges."""
        cold_junction, connectors = self._at
        values = [0.0] * len(self.codec.names)
        values[cold_junction] = cold_junction_c
        for c, temp, status in connectors:
            values[temp], values[status] = readings.get(c, (0.0, 2))
        return self.codec.pack(values)


class ModuleLayout:
    """The module's frames as its DBC defines them, at the IDs set on the module (``frame_ids``:
    message name → ID; the DBC's own IDs otherwise). The reader and the simulator's sender share it."""

    def __init__(self, dbc: str | None = None, frame_ids: Mapping[str, int] | None = None) -> None:
        db, ids = database(dbc), dict(frame_ids or {})
        unknown = set(ids) - set(FRAMES)
        if unknown:
            raise ValueError(f"can_thermocouples.frame_ids: unknown message(s) {', '.join(sorted(unknown))}; "
                             f"the CANmod.temp's are {', '.join(FRAMES)}")
        self.frames: dict[str, Frame] = {}
        for name, (connectors, cold_junction, suffix) in FRAMES.items():
            try:
                message = db.get_message_by_name(name)
            except KeyError:
                raise ValueError(f"DBC {dbc or SHIPPED_DBC} has no message {name!r}: not the CANmod.temp's "
                                 f"layout (its messages: {', '.join(FRAMES)})") from None
            signals = (cold_junction, *(f"{c}{kind}{suffix}" for c in connectors for kind in ("Temp", "Status")))
            missing = [sig for sig in signals if sig not in {s.name for s in message.signals}]
            if missing:
                raise ValueError(f"DBC {dbc or SHIPPED_DBC}: message {name} lacks signal(s) {', '.join(missing)}")
            self.frames[name] = Frame(name, int(ids.get(name, message.frame_id)), FrameCodec(message), cold_junction,
                                      tuple((c, f"{c}Temp{suffix}", f"{c}Status{suffix}") for c in connectors))
        by_id = {f.frame_id: f for f in self.frames.values()}
        if len(by_id) != len(self.frames):
            raise ValueError(f"can_thermocouples.frame_ids: two messages share an ID ({ids})")
        self.by_id = by_id


@cache
def _layout(dbc: str | None, frame_ids: tuple[tuple[str, int], ...]) -> ModuleLayout:
    return ModuleLayout(dbc, dict(frame_ids))


def module_layout(config: CanThermocoupleConfig) -> ModuleLayout:
    """The layout of ``config``'s module (built once per DBC and IDs)."""
    return _layout(config.dbc, tuple(sorted(config.frame_ids.items())))


def open_bus(config: CanThermocoupleConfig) -> can.BusABC:
    """The python-can bus of ``config``; OSError naming it when it cannot be opened."""
    options = {"bitrate": config.bitrate, **config.options}
    if config.interface in ("virtual", "socketcand"):
        options.pop("bitrate")
    try:
        return can.Bus(interface=config.interface, channel=config.channel, **options)
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        raise OSError(f"cannot open CAN bus {config.interface}:{config.channel}: {exc}") from exc


class CanThermocouples:
    """Latest reading of each thermocouple (config: name → module connector); high-resolution frames
    win over standard ones while fresh. Frames of other IDs are counted in `foreign_frames`."""

    def __init__(self, config: CanThermocoupleConfig | None = None, bus: can.BusABC | None = None,
                 clock: Clock = REAL_CLOCK) -> None:
        self.config = config or CanThermocoupleConfig()
        bad = {n: c for n, c in self.config.channels.items() if c not in CONNECTORS}
        if bad:
            raise ValueError(f"can_thermocouples.channels {bad}: give each thermocouple a module connector, one of "
                             f"{', '.join(CONNECTORS)} (as labelled on the CANmod.temp)")
        self.layout = module_layout(self.config)
        self.channels = tuple(self.config.channels)
        self._channels = tuple(self.config.channels.items())
        self.clock = clock
        self._owns_bus = bus is None
        self._bus = open_bus(self.config) if bus is None else bus
        self._frames = self.layout.by_id
        self._latest: dict[str, tuple[float, float, int, float, bool]] = {}
        self.bad_frames = 0
        self.foreign_frames = 0   # frames whose ID is none of the module's (a wrong ID in rig.toml?)
        self.foreign_ids: set[int] = set()
        self.frames = 0   # frames received
        self.last_error = ""
        # a simulated clock whose frames carry its own time: read each frame at its stamp, and
        # hold back one from the simulator's future (it runs a little ahead in its own process)
        self._stamped = bool(getattr(clock, "stamps_frames", False))
        self._held: can.Message | None = None

    def _drain(self) -> None:
        now = self.clock.now()
        stamped, recv, frames, latest = self._stamped, self._bus.recv, self._frames, self._latest
        timeout_s = self.config.frame_timeout_s
        msg, self._held = self._held, None
        while msg is not None or (msg := recv(timeout=0)) is not None:
            if stamped and msg.timestamp > now + 1e-6:
                self._held = msg   # sent at a later simulated time: it belongs to a later read
                return
            self.frames += 1
            frame = frames.get(msg.arbitration_id)
            if frame is None or msg.is_error_frame:
                self.foreign_frames += 1
                if len(self.foreign_ids) < 32:
                    self.foreign_ids.add(msg.arbitration_id)
                msg = None
                continue
            t = msg.timestamp if stamped else now
            try:
                readings = frame.decode(msg.data)
            except ValueError as exc:
                self.bad_frames += 1
                self.last_error = f"undecodable frame 0x{msg.arbitration_id:X} {bytes(msg.data).hex()}: {exc}"
                msg = None
                continue
            msg = None
            if frame.high_resolution:
                for connector, temp, status, cj in readings:
                    latest[connector] = (t, temp, status, cj, True)
                continue
            for connector, temp, status, cj in readings:
                previous = latest.get(connector)
                if previous is not None and previous[4] and t - previous[0] < timeout_s:
                    continue  # keep the finer reading while it is fresh
                latest[connector] = (t, temp, status, cj, False)

    def read(self) -> dict[str, TcSample]:
        self._drain()
        now, timeout_s, latest = self.clock.now(), self.config.frame_timeout_s, self._latest
        out = {}
        for name, ch in self._channels:
            reading = latest.get(ch)
            if reading is None or now - reading[0] > timeout_s:
                age = "no frame yet" if reading is None else f"last frame {now - reading[0]:.1f} s ago"
                out[name] = TcSample(now, name, math.nan, TcStatus.STALE, detail=age)
                continue
            t, temp, status, cj, _ = reading
            state = MODULE_STATUS[status]
            out[name] = TcSample(t, name, temp if state is TcStatus.OK else math.nan, state, cj)
        return out

    def close(self) -> None:
        if self._owns_bus:
            self._bus.shutdown()

    def __enter__(self) -> CanThermocouples:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
