"""Two small ASGI middlewares (Starlette has neither built in): the security headers of every
answer, and the audit line of every control and user request once its outcome is known."""

from __future__ import annotations

from typing import Any

from .access import AuditLog

CSP = "default-src 'self'; img-src 'self' blob: data:; object-src 'none'; base-uri 'none'; frame-ancestors 'none'"
AUDITED = frozenset({"POST", "DELETE"})   # control and user requests (a catalog query is a read: not audited)
READ_ONLY_POSTS = frozenset({"/catalog/sql"})


class SecurityHeaders:
    """The page under a Content-Security-Policy of its own origin only; no sniffing of types; API
    answers never cached (the page and its static files say their own)."""

    def __init__(self, app: Any) -> None:
        self.app = app

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        page = scope["path"] == "/" or scope["path"].startswith("/static/")

        async def send_with_headers(message: dict) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                if not page and b"text/event-stream" not in dict(headers).get(b"content-type", b""):
                    headers = [(k, v) for k, v in headers if k.lower() != b"cache-control"]
                    headers.append((b"cache-control", b"no-store"))
                headers += [(b"content-security-policy", CSP.encode()), (b"x-content-type-options", b"nosniff"),
                            (b"referrer-policy", b"no-referrer")]
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, send_with_headers)


class Audited:
    """audit.jsonl gets who called which control endpoint from where, and the answer's status."""

    def __init__(self, app: Any, audit: AuditLog) -> None:
        self.app, self.audit = app, audit

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] != "http" or scope["method"] not in AUDITED or scope["path"] in READ_ONLY_POSTS:
            await self.app(scope, receive, send)
            return
        status = [500]

        async def watch(message: dict) -> None:
            if message["type"] == "http.response.start":
                status[0] = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, watch)
        finally:
            route = scope.get("route")
            state = scope.get("state") or {}
            client = scope.get("client")
            self.audit.write(state.get("user"), client[0] if client else "unknown", scope["method"],
                             getattr(route, "path", scope["path"]), status[0], path=scope["path"])
