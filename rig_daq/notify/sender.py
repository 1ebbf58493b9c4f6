"""The sender: a thread that takes the outbox's messages to their targets, each target at most the
SMTP timeout a try, a message tried again later (doubling, up to `[notify] retry_max_s`) until
every target took it. It never runs in a test's thread: the test only writes to the outbox."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

from rig_daq.config import NotifyConfig

from .deliver import send
from .outbox import Message, Outbox

log = logging.getLogger(__name__)
Send = Callable[[str, Message, NotifyConfig], "str | None"]


def deliver_due(outbox: Outbox, config: NotifyConfig, now: float | None = None, sender: Send = send) -> int:
    """One pass: every message due, to each target it has not reached; how many messages were tried."""
    now = time.time() if now is None else now
    due = [m for m in outbox.messages() if m.next_try <= now]
    for message in due:
        outbox.tried(message, {target: sender(target, message, config) for target in message.pending})
    return len(due)


class Sender:
    """`deliver_due` in a daemon thread, woken by a new message or every ``poll_s``."""

    def __init__(self, outbox: Outbox, config: NotifyConfig, poll_s: float = 5.0) -> None:
        self.outbox, self.config, self.poll_s = outbox, config, poll_s
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name="notify-sender", daemon=True)

    def start(self) -> Sender:
        self.thread.start()
        return self

    def stop(self, timeout_s: float = 5.0) -> None:
        self._stop.set()
        self.outbox.arrived.set()
        self.thread.join(timeout_s)

    def _run(self) -> None:
        now: float | None = float("inf")   # at start (after a restart, say) every message is tried at once
        while not self._stop.is_set():
            self.outbox.arrived.clear()
            try:
                deliver_due(self.outbox, self.config, now)
            except Exception as exc:   # a full disk under the outbox: the thread lives, the next pass tries again
                log.warning("notifications: %s", exc)
            now = None
            self.outbox.arrived.wait(self.poll_s)


def drain(outbox: Outbox, config: NotifyConfig, within_s: float) -> list[Message]:
    """Try what is due now and again as it falls due, for at most ``within_s`` (a command about to end);
    the messages still pending, which stay in the outbox for the next command or the service."""
    deadline = time.monotonic() + within_s
    while True:
        deliver_due(outbox, config)
        left = outbox.messages()
        if not left or time.monotonic() >= deadline:
            return left
        wait = min(m.next_try for m in left) - time.time()
        if wait > deadline - time.monotonic():
            return left
        time.sleep(max(wait, 0.0))
