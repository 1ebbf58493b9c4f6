"""The outbox: each message a JSON file in `DATA_DIR/.notify/outbox`, written before anyone is told,
so that a dead mail server costs no sample and a restart loses no message. A message is removed
once every target took it; each try is a line of `DATA_DIR/.notify/log.csv`.

A finished run's events.csv is not written again (its Parquet twins and the store's copy are made
from it); what became of the word about a run is in that log, by run id.
"""

from __future__ import annotations

import csv
import json
import os
import threading
import time
import uuid
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from rig_daq.runfolder import replace_atomically

FOLDER = ".notify"   # hidden: the data folder's scans for run folders leave it out
LOG_COLUMNS = ("utc", "message", "run_id", "event", "target", "outcome", "detail")
FIRST_RETRY_S = 15.0


@dataclass
class Message:
    """One word to the technician: ``text`` for a person, ``fields`` for a program (never a token)."""

    event: str
    text: str
    fields: dict[str, Any]
    targets: dict[str, str]            # target → "" (to send) or "sent"
    id: str = field(default_factory=lambda: f"{datetime.now(UTC):%Y%m%dT%H%M%S}-{uuid.uuid4().hex[:8]}")
    tries: int = 0
    next_try: float = 0.0              # time.time() of the next try

    @property
    def pending(self) -> list[str]:
        return [t for t, state in self.targets.items() if state != "sent"]


class Outbox:
    """The messages of one data folder; safe for the service's threads and its sender together."""

    def __init__(self, data_dir: Path, retry_max_s: float = 3600.0) -> None:
        self.folder = Path(data_dir) / FOLDER / "outbox"
        self.log_path = Path(data_dir) / FOLDER / "log.csv"
        self.retry_max_s = retry_max_s
        self.lock = threading.RLock()
        self.arrived = threading.Event()   # a sender waits on it

    def put(self, event: str, text: str, fields: dict[str, Any], targets: tuple[str, ...]) -> Message | None:
        """A message to every target, on disk before this returns; None when there is no target."""
        if not targets:
            return None
        message = Message(event, text, fields, dict.fromkeys(targets, ""))
        self.folder.mkdir(parents=True, exist_ok=True)
        self._save(message)
        self.arrived.set()
        return message

    def messages(self) -> list[Message]:
        """Every message still to send, oldest first (a file that is not ours is left alone)."""
        out = []
        for path in sorted(self.folder.glob("*.json")) if self.folder.is_dir() else ():
            try:
                message = Message(**json.loads(path.read_text()))
            except (OSError, ValueError, TypeError):
                continue
            if isinstance(message.targets, dict) and isinstance(message.fields, dict):
                out.append(message)
        return out

    def tried(self, message: Message, results: dict[str, str | None]) -> None:
        """Each target's try (None: it took the message, else why not); the message goes once all took it."""
        for target, error in results.items():
            self.log(message, target, "sent" if error is None else "failed", error or "")
            if error is None:
                message.targets[target] = "sent"
        message.tries += 1
        path = self.folder / f"{message.id}.json"
        with self.lock:
            if not message.pending:
                path.unlink(missing_ok=True)
                return
            message.next_try = time.time() + min(FIRST_RETRY_S * 2 ** (message.tries - 1), self.retry_max_s)
            self._save(message)

    def log(self, message: Message, target: str, outcome: str, detail: str) -> None:
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        with self.lock:
            new = not self.log_path.exists()
            # appended, never through a link: a writer does not change a file it did not write
            fd = os.open(self.log_path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o644)
            with os.fdopen(fd, "a", newline="", encoding="utf-8") as f:
                writer = csv.writer(f)
                if new:
                    writer.writerow(LOG_COLUMNS)
                writer.writerow([datetime.now(UTC).isoformat(timespec="seconds"), message.id,
                                 message.fields.get("run_id", ""), message.event, target, outcome, detail[:500]])
                f.flush()
                os.fsync(f.fileno())

    def _save(self, message: Message) -> None:
        with self.lock:
            replace_atomically(self.folder / f"{message.id}.json",
                               lambda tmp: tmp.write_text(json.dumps(asdict(message))))
