"""Live samples to any number of subscribers; a slow one loses its oldest items, never slows the rig."""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any


@dataclass
class Subscription:
    queue: queue.Queue = field(default_factory=lambda: queue.Queue(maxsize=2000))
    dropped: int = 0

    def get(self, timeout: float | None = None) -> tuple[str, dict[str, Any], str | None] | None:
        """The next item; None if nothing came within ``timeout`` (0: do not wait)."""
        try:
            return self.queue.get_nowait() if timeout == 0 else self.queue.get(timeout=timeout)
        except queue.Empty:
            return None


class Broadcaster:
    """Items are (kind, data, text): ``text`` is ``encode(kind, data)``, computed once per item
    however many subscribers there are (the stream would otherwise serialise it once for each)."""

    def __init__(self, encode: Callable[[str, dict[str, Any]], str] | None = None) -> None:
        self.encode = encode
        self._subscribers: list[Subscription] = []
        self._lock = threading.Lock()
        self.published = 0

    def subscribe(self, maxsize: int = 2000) -> Subscription:
        sub = Subscription(queue.Queue(maxsize=maxsize))
        with self._lock:
            self._subscribers.append(sub)
        return sub

    def unsubscribe(self, sub: Subscription) -> None:
        with self._lock:
            if sub in self._subscribers:
                self._subscribers.remove(sub)

    @property
    def listening(self) -> bool:
        return bool(self._subscribers)

    def publish(self, kind: str, data: dict[str, Any]) -> None:
        self.published += 1
        if not self._subscribers:
            return
        with self._lock:
            subscribers = list(self._subscribers)
        item = (kind, data, self.encode(kind, data) if self.encode is not None else None)
        for sub in subscribers:
            try:
                sub.queue.put_nowait(item)
            except queue.Full:
                try:
                    sub.queue.get_nowait()
                except queue.Empty:
                    pass
                sub.dropped += 1
                try:
                    sub.queue.put_nowait(item)
                except queue.Full:
                    pass
