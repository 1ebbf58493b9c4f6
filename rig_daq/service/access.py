"""Who may call what: the one table (README prints it), the sign-in check that reads it, the
slowing of failed sign-ins per address, and the audit log of every control and user request."""

from __future__ import annotations

import json
import threading
import time
from collections import deque
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from .users import ROLES, User

OPEN = "anyone"   # no token: the page itself and /health
# (method, path as routed, the least role that may call it, what it is). Abort is every signed-in
# user's: a safe stop is never refused to someone watching the rig.
ACCESS: tuple[tuple[str, str, str, str], ...] = (
    ("GET", "/health", OPEN, "liveness, version, warnings"),
    ("GET", "/", OPEN, "the dashboard page (its data calls need a token)"),
    ("GET", "/whoami", "viewer", "the signed-in user, their role, and whether they may start a test"),
    ("GET", "/rig", "viewer", "the rig's state and readings"),
    ("GET", "/protocol", "viewer", "what a start form needs"),
    ("GET", "/expected", "viewer", "the model's expectation of a test"),
    ("GET", "/runs", "viewer", "the runs"),
    ("GET", "/runs/{run_id}", "viewer", "one run"),
    ("GET", "/runs/{run_id}/files", "viewer", "a run's files"),
    ("GET", "/runs/{run_id}/files/{name:path}", "viewer", "one file of a run"),
    ("GET", "/runs/{run_id}/series", "viewer", "a run's plot series"),
    ("GET", "/runs/{run_id}/stream", "viewer", "a run's live stream"),
    ("GET", "/runs/{run_id}/export", "viewer", "a finished run as MDF4, one zip, or Parquet"),
    ("GET", "/runs/{run_id}/report", "viewer", "a finished run's test report (PDF)"),
    ("GET", "/compare", "viewer", "stored runs side by side: one channel, limits, model, key figures"),
    ("GET", "/catalog/runs", "viewer", "the stored runs"),
    ("POST", "/catalog/sql", "viewer", "a read-only query of the store"),
    ("GET", "/plans", "viewer", "the test plans"),
    ("GET", "/plans/{name}", "viewer", "one test plan, cell by cell"),
    ("GET", "/plans/{name}/report/{file}", "viewer", "a file of a done plan's report"),
    ("POST", "/plans/{name}/accept", "operator", "take an aborted cell's run as its result, with a reason"),
    ("POST", "/runs", "operator", "start a test, or a test plan's next cell (and fault drills on the simulator)"),
    ("POST", "/runs/{run_id}/abort", "viewer", "safe stop of a test"),
    ("GET", "/users", "admin", "the users"),
    ("POST", "/users", "admin", "make a user (its token is shown once)"),
    ("DELETE", "/users/{name}", "admin", "remove a user"),
    ("POST", "/users/{name}/token", "admin", "a new token for a user (the old one dies)"),
)
RULES = {(method, path): role for method, path, role, _ in ACCESS}
FAILURES_ALLOWED, FAILURE_WINDOW_S, BLOCKED_S = 10, 60.0, 60.0


def markdown() -> str:
    """The table as README shows it."""
    lines = ["| endpoint | what | " + " | ".join(ROLES) + " |", "|---|---|" + "---|" * len(ROLES)]
    for method, path, role, what in ACCESS:
        marks = " | ".join("●" if allowed(User("", r), method, path) else "" for r in ROLES)
        lines.append(f"| `{method} {path}` | {what}{' (no token)' if role == OPEN else ''} | {marks} |")
    return "\n".join(lines)


def allowed(user: User | None, method: str, path: str) -> bool:
    """Whether ``user`` (None: no token) may call the endpoint, by the table."""
    role = RULES[(method, path)]
    return role == OPEN or (user is not None and user.may(role))


class SignInGuard:
    """Failed sign-ins per address: after ``allowed`` in FAILURE_WINDOW_S, 429 for BLOCKED_S."""

    def __init__(self, allowed: int = FAILURES_ALLOWED) -> None:
        self.allowed = allowed
        self._failures: dict[str, deque[float]] = {}
        self._blocked_until: dict[str, float] = {}
        self._lock = threading.Lock()

    def blocked_for_s(self, address: str) -> float:
        with self._lock:
            return max(0.0, self._blocked_until.get(address, 0.0) - time.monotonic())

    def failed(self, address: str) -> None:
        now = time.monotonic()
        with self._lock:
            times = self._failures.setdefault(address, deque())
            times.append(now)
            while times and times[0] < now - FAILURE_WINDOW_S:
                times.popleft()
            if len(times) >= self.allowed:
                self._blocked_until[address] = now + BLOCKED_S
                times.clear()


class AuditLog:
    """audit.jsonl in the data folder: a line per control or user request, appended (it survives restarts)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._lock = threading.Lock()

    def write(self, user: User | None, address: str, method: str, endpoint: str, status: int, **more: Any) -> None:
        line = {"utc": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3] + "Z",
                "user": user.name if user else None, "role": user.role if user else None, "address": address,
                "endpoint": f"{method} {endpoint}", "outcome": status, **more}
        with self._lock, self.path.open("a", encoding="utf-8") as handle:
            handle.write(json.dumps(line) + "\n")


def proxy_options(trusted_proxies: list[str]) -> dict[str, Any]:
    """uvicorn's proxy settings: X-Forwarded-For believed from the named proxies only, and from no one
    by default (uvicorn's own default believes it from 127.0.0.1, so any local client could name any
    address to the sign-in lockout and the audit log)."""
    return {"proxy_headers": bool(trusted_proxies), "forwarded_allow_ips": ",".join(trusted_proxies) or ""}
