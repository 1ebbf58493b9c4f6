"""A run's live stream (GET /runs/{run_id}/stream): its events, and a quick way in for live runs.

The events are the same on both ways in: the run, a dashboard's history, then the log's chunks
until the end. The FastAPI route serves every request; `LiveStreams` serves, before it, only those
it can check whole in a few microseconds: a signed-in user whose role may read streams, known
query parameters with valid values, a run that is live. Anything else goes on to the route, which
answers it (401, 403, 404, 422, 429, a finished run) as for any endpoint. FastAPI's own work for a
request (routing, solving its dependencies) is about 0.3 ms here: 50 dashboards connecting at once
held every other answer up by tens of milliseconds (bench/api_burst.py).
"""

from __future__ import annotations

import asyncio
import re
from collections.abc import AsyncIterator, Callable
from typing import Any
from urllib.parse import parse_qsl

from fastapi.security.utils import get_authorization_scheme_param

from rig_daq.live import Cursor, sse

from .access import RULES, SignInGuard
from .users import Directory

MAX_POINTS = 20000
STREAM_CHUNK = 32_768  # bytes a write, about: a late joiner's catch-up shares each turn of the event loop
STREAM_POLL_S = 0.05   # a subscriber reads the log this often: latency bound, no thread per client
SINCE = ("start", "now")
ROUTE = "/runs/{run_id}/stream"
PATH = re.compile(r"/runs/([^/]+)/stream")
HEADERS = [(b"content-type", b"text/event-stream; charset=utf-8"), (b"cache-control", b"no-cache"),
           (b"x-accel-buffering", b"no")]   # as the route's StreamingResponse sends them


def opened(manager: Any, run_id: str, points: int | None, since: str
           ) -> tuple[dict[str, Any], Cursor | None, dict[str, Any] | None] | None:
    """The run's meta, a cursor into its log (None: the run is not live) and, with ``points``, its
    history so far; None when there is no such run."""
    meta = manager.run(run_id)
    if meta is None:
        return None
    test = manager.test
    live = meta.get("outcome") == "running" and test is not None and test.folder.meta["id"] == run_id
    if live and points is not None:
        cursor, history = manager.broadcaster.snapshot(points)
        return meta, cursor, history
    return meta, manager.broadcaster.subscribe(from_start=since == "start") if live else None, None


async def events(meta: dict[str, Any], cursor: Cursor | None, history: dict[str, Any] | None,
                 still: Callable[[], bool]) -> AsyncIterator[bytes]:
    """The stream's bytes: run, history, then the log's chunks (no Python per item) while ``still()``."""
    yield sse("run", meta)
    if history is not None:
        yield sse("history", history)
    if cursor is None:
        yield sse("end", meta)
        return
    while still():
        chunk = cursor.take(STREAM_CHUNK)
        if chunk:
            yield chunk
        if cursor.done:
            return
        # a late joiner catching up gives way between writes: the loop keeps answering others
        await asyncio.sleep(STREAM_POLL_S if len(chunk) < STREAM_CHUNK else 0)


def _query(raw: bytes) -> tuple[int | None, str] | None:
    """``points`` and ``since`` when each is known, given at most once and valid; else None."""
    try:
        pairs = parse_qsl(raw.decode("ascii"), keep_blank_values=True, strict_parsing=bool(raw))
    except (UnicodeDecodeError, ValueError):
        return None
    given = dict(pairs)
    if len(given) != len(pairs) or not set(given) <= {"points", "since"}:
        return None
    points, since = given.get("points"), given.get("since", "start")
    if since not in SINCE or (points is not None and not (points.isdigit() and 2 <= int(points) <= MAX_POINTS)):
        return None
    return (None if points is None else int(points)), since


class LiveStreams:
    """The quick way in (see the module's note); an ASGI middleware inside the security headers."""

    def __init__(self, app: Any, manager: Any, directory: Directory, guard: SignInGuard) -> None:
        self.app, self.manager, self.directory, self.guard = app, manager, directory, guard
        self.role = RULES[("GET", ROUTE)]

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        served = scope["type"] == "http" and scope["method"] == "GET" and self._open(scope)
        if not served:
            await self.app(scope, receive, send)
            return
        user, token, (meta, cursor, history) = served
        gone = asyncio.ensure_future(_disconnected(receive))
        try:
            await send({"type": "http.response.start", "status": 200, "headers": HEADERS})
            still = lambda: not gone.done() and self.directory.still(user, token)  # noqa: E731
            async for chunk in events(meta, cursor, history, still):
                await send({"type": "http.response.body", "body": chunk, "more_body": True})
            if not gone.done():
                await send({"type": "http.response.body", "body": b"", "more_body": False})
        finally:
            gone.cancel()

    def _open(self, scope: dict) -> Any:
        """(user, token, what opened() gives) when this request is one to serve here; else None."""
        match = PATH.fullmatch(scope["path"])
        query = _query(scope.get("query_string", b"")) if match else None
        if query is None:
            return None
        authorization = dict(scope.get("headers") or []).get(b"authorization", b"").decode("latin-1")
        scheme, token = get_authorization_scheme_param(authorization)   # as FastAPI's HTTPBearer reads it
        if scheme.lower() != "bearer" or not token:
            return None
        client = scope.get("client")
        if self.guard.blocked_for_s(client[0] if client else "unknown") > 0:
            return None
        user = self.directory.who(token)
        if user is None or not user.may(self.role):
            return None
        stream = opened(self.manager, match.group(1), *query)
        if stream is None or stream[1] is None:   # no such run, or not live: the route answers
            return None
        return user, token, stream


async def _disconnected(receive: Any) -> None:
    """Returns when the client has gone (its request, already read, comes first)."""
    while (await receive())["type"] != "http.disconnect":
        pass
