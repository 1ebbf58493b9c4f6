"""Live samples to any number of subscribers, and the run so far to those who join late.

The service keeps every item of the current run in one append-only log of encoded chunks
(``keep=True``); a subscriber is a cursor into it, so a slow one lags but loses nothing and never
slows the rig, and one that joins late starts from the beginning. Each item is encoded once, however many read it.
About 70 MB for an 8 h run (318,000 items), given up when the next run starts. Without ``keep`` (the
CLI's own test) nothing is kept and nothing is encoded.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import orjson

from rig_daq.live_history import History

# NaN and ±inf go out as null (JSON has none: an open thermocouple reads NaN), numpy scalars as numbers
JSON_OPTIONS = orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS


def encode(value: Any) -> bytes:
    """The one JSON encoder of the service: its answers (rig_daq.service.app.JsonAnswer) and its streams.
    orjson rather than the stdlib's: each of a run's items is encoded once (10 Hz × the pace), and a
    dashboard's history (up to 10 × 20,000 numbers) on each connect, on the event loop; orjson takes a
    tenth of the time (bench/stream_encode.py)."""
    return orjson.dumps(value, option=JSON_OPTIONS)


def sse(kind: str, data: dict[str, Any]) -> bytes:
    """One server-sent event, encoded."""
    return b"event: " + kind.encode() + b"\ndata: " + encode(data) + b"\n\n"


class Log:
    """One run's items, encoded: chunks of bytes, each a batch of items as they were published."""

    def __init__(self) -> None:
        self.chunks: list[bytes] = []
        self.closed = False   # the end item is in: a cursor at the last chunk is done


@dataclass
class Cursor:
    log: Log
    position: int = 0

    def take(self, most_bytes: int) -> bytes:
        """The chunks published since the last call, about ``most_bytes`` at most (at least one
        chunk); b"" when there is none. No Python per item: a late joiner's catch-up is a few joins."""
        chunks, start = self.log.chunks, self.position
        end, size, i = len(chunks), 0, start
        while i < end and size < most_bytes:
            size += len(chunks[i])
            i += 1
        self.position = i
        return b"" if i == start else chunks[start] if i == start + 1 else b"".join(chunks[start:i])

    @property
    def done(self) -> bool:
        """Every item of the run read, its end included."""
        return self.log.closed and self.position >= len(self.log.chunks)


class Broadcaster:
    def __init__(self, keep: bool = False) -> None:
        self.keep = keep
        self._lock = threading.Lock()
        self._log = Log()
        self.history = History()

    def reset(self) -> None:
        """A new run: a fresh log (streams still reading the old one finish it)."""
        with self._lock:
            self._log, self.history = Log(), History()

    @property
    def listening(self) -> bool:
        return self.keep

    def publish(self, kind: str, data: dict[str, Any]) -> None:
        if self.keep:
            self.relay(sse(kind, data), [(kind, data)])

    def relay(self, text: bytes, items: Iterable[tuple[str, dict[str, Any]]]) -> None:
        """Items encoded together as ``text`` (in another process: rig_daq.service.worker), and each
        for the history. The log and the history move together (see snapshot)."""
        with self._lock:
            log, history = self._log, self.history
            if text:
                log.chunks.append(text)
            for kind, data in items:
                history.add(kind, data)
                if kind == "end":
                    log.closed = True

    def subscribe(self, from_start: bool = True) -> Cursor:
        """A cursor at the run's first item, or (``from_start`` False) at the next one."""
        with self._lock:
            return Cursor(self._log, 0 if from_start else len(self._log.chunks))

    def snapshot(self, points: int) -> tuple[Cursor, dict[str, Any]]:
        """The run so far downsampled to at most ``points`` a series, and a cursor at the first item
        it does not hold: history then live, nothing twice and nothing missed."""
        with self._lock:
            return Cursor(self._log, len(self._log.chunks)), self.history.view(points)
