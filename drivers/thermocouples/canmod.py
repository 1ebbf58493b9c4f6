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
from functools import cache
from importlib import resources

import can
import cantools

from drivers.clock import REAL_CLOCK, Clock
from drivers.config import CanThermocoupleConfig

from .sample import TcSample, TcStatus

# python-can's socketcand client warns at every frame split across two TCP reads, which is normal
# on a busy gateway and which it handles itself
logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)

MODULE_STATUS = {0: TcStatus.OK, 1: TcStatus.COLD_JUNCTION_ERROR, 2: TcStatus.OPEN_CIRCUIT, 3: TcStatus.OUT_OF_RANGE}
CHANNELS = (1, 2, 3, 4)


@cache
def database() -> cantools.database.can.Database:
    path = resources.files("drivers.thermocouples").joinpath("canmod_temp.dbc")
    return cantools.database.load_string(path.read_text(), database_format="dbc")


def standard_message() -> cantools.database.can.Message:
    return database().get_message_by_name("CANmodTemp_Standard")


HIGH_RES = {"CANmodTemp_HighRes12": (1, 2), "CANmodTemp_HighRes34": (3, 4)}


def high_res_messages() -> list[cantools.database.can.Message]:
    return [database().get_message_by_name(name) for name in HIGH_RES]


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
        self._signals = [(s.name, s.start, (1 << s.length) - 1, float(s.scale), float(s.offset))
                         for s in message.signals]

    def decode(self, data: bytes) -> dict[str, float]:
        if len(data) != 8:
            raise ValueError(f"{self.message.name} needs 8 bytes, got {len(data)}")
        raw = int.from_bytes(data, "little")
        return {name: ((raw >> start) & mask) * scale + offset for name, start, mask, scale, offset in self._signals}

    def encode(self, values: dict[str, float]) -> bytes:
        raw = 0
        for name, start, mask, scale, offset in self._signals:
            count = round((values[name] - offset) / scale)
            raw |= min(max(count, 0), mask) << start
        return raw.to_bytes(8, "little")


@cache
def codec(frame_id: int) -> FrameCodec:
    return FrameCodec(database().get_message_by_frame_id(frame_id))


@cache
def _layout(frame_id: int) -> tuple[FrameCodec, tuple[tuple[int, str, str], ...]]:
    frame = codec(frame_id)
    channels = HIGH_RES.get(frame.message.name, CHANNELS)
    return frame, tuple((ch, f"Ch{ch}Temp", f"Ch{ch}Status") for ch in channels)


def decode(frame_id: int, data: bytes) -> list[tuple[int, float, int, float]]:
    """(module channel, °C, module status, cold junction °C) for each channel a frame carries."""
    frame, channels = _layout(frame_id)
    values = frame.decode(bytes(data))
    cj = float(values["CJTemp"])
    return [(ch, float(values[temp]), int(values[status]), cj) for ch, temp, status in channels]


class CanThermocouples:
    """Latest reading of each configured channel; high-resolution frames win over standard ones."""

    def __init__(self, config: CanThermocoupleConfig | None = None, bus: can.BusABC | None = None,
                 clock: Clock = REAL_CLOCK) -> None:
        self.config = config or CanThermocoupleConfig()
        bad = {n: c for n, c in self.config.channels.items() if c not in CHANNELS}
        if bad:
            raise ValueError(f"thermocouple channels {bad} are not module channels {CHANNELS}")
        self.channels = tuple(self.config.channels)
        self.clock = clock
        self._owns_bus = bus is None
        if bus is None:
            options = {"bitrate": self.config.bitrate, **self.config.options}
            if self.config.interface in ("virtual", "socketcand"):
                options.pop("bitrate")
            try:
                bus = can.Bus(interface=self.config.interface, channel=self.config.channel, **options)
            except (can.CanError, OSError, ValueError, ImportError) as exc:
                raise OSError(f"cannot open CAN bus {self.config.interface}:{self.config.channel}: {exc}") from exc
        self._bus = bus
        self._high_res_ids = {m.frame_id for m in high_res_messages()}
        self._ids = {standard_message().frame_id} | self._high_res_ids
        self._latest: dict[int, tuple[float, float, int, float, bool]] = {}
        self.bad_frames = 0
        self.frames = 0   # frames received
        self.last_error = ""
        # a simulated clock whose frames carry its own time: read each frame at its stamp, and
        # hold back one from the simulator's future (it runs a little ahead in its own process)
        self._stamped = bool(getattr(clock, "stamps_frames", False))
        self._held: can.Message | None = None

    def _drain(self) -> None:
        now = self.clock.now()
        stamped = self._stamped
        while (msg := self._held or self._bus.recv(timeout=0)) is not None:
            if stamped and msg.timestamp > now + 1e-6:
                self._held = msg   # sent at a later simulated time: it belongs to a later read
                return
            self._held = None
            self.frames += 1
            if msg.arbitration_id not in self._ids or msg.is_error_frame:
                continue
            t = msg.timestamp if stamped else now
            try:
                readings = decode(msg.arbitration_id, msg.data)
            except ValueError as exc:
                self.bad_frames += 1
                self.last_error = f"undecodable frame 0x{msg.arbitration_id:X} {bytes(msg.data).hex()}: {exc}"
                continue
            high_res = msg.arbitration_id in self._high_res_ids
            for ch, temp, status, cj in readings:
                previous = self._latest.get(ch)
                if not high_res and previous is not None and previous[4] and t - previous[0] < \
                        self.config.frame_timeout_s:
                    continue  # keep the finer reading while it is fresh
                self._latest[ch] = (t, temp, status, cj, high_res)

    def read(self) -> dict[str, TcSample]:
        self._drain()
        now = self.clock.now()
        out = {}
        for name, ch in self.config.channels.items():
            latest = self._latest.get(ch)
            if latest is None or now - latest[0] > self.config.frame_timeout_s:
                age = "no frame yet" if latest is None else f"last frame {now - latest[0]:.1f} s ago"
                out[name] = TcSample(now, name, math.nan, TcStatus.STALE, detail=age)
                continue
            t, temp, status, cj, _ = latest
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
