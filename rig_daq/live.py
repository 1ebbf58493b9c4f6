"""Live samples to any number of subscribers, and the run so far to those who join late.

The service keeps every item of the current run in one append-only log (``keep=True``); a
subscriber is a cursor into it, so a slow one lags but loses nothing and never slows the rig, and
one that joins late starts from the beginning. Each item is encoded once, however many read it.
About 70 MB for an 8 h run (318,000 items), given up when the next run starts. Without ``keep`` (the
CLI's own test) nothing is kept and nothing is encoded.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rig_daq.live_history import History

END = "event: end\n"   # the last item of a run starts so (sse's encoding)


@dataclass
class Cursor:
    log: list[str]
    position: int = 0

    def take(self, most: int) -> list[str]:
        """The items published since the last call (at most ``most``); [] when there is none."""
        items = self.log[self.position:self.position + most]
        self.position += len(items)
        return items


class Broadcaster:
    def __init__(self, encode: Callable[[str, dict[str, Any]], str] | None = None, keep: bool = False) -> None:
        self.encode = encode
        self.keep = keep
        self._lock = threading.Lock()
        self._log: list[str] = []   # encoded items only: a (kind, text) pair would cost 56 bytes more each
        self.history = History()
        self.published = 0

    def reset(self) -> None:
        """A new run: a fresh log (streams still reading the old one finish it)."""
        with self._lock:
            self._log, self.history = [], History()

    @property
    def listening(self) -> bool:
        return self.keep

    def publish(self, kind: str, data: dict[str, Any]) -> None:
        self.published += 1
        if not self.keep:
            return
        text = self.encode(kind, data) if self.encode is not None else f"event: {kind}\n\n"
        with self._lock:   # the log and the history move together (see snapshot)
            self._log.append(text)
            self.history.add(kind, data)

    def subscribe(self, from_start: bool = True) -> Cursor:
        """A cursor at the run's first item, or (``from_start`` False) at the next one."""
        with self._lock:
            return Cursor(self._log, 0 if from_start else len(self._log))

    def snapshot(self, points: int) -> tuple[Cursor, dict[str, Any]]:
        """The run so far downsampled to at most ``points`` a series, and a cursor at the first item
        it does not hold: history then live, nothing twice and nothing missed."""
        with self._lock:
            return Cursor(self._log, len(self._log)), self.history.view(points)
