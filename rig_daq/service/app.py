"""The REST API, composed: sign-in on every route (the table in access.py), the middleware, and one
module of routes per area (rig_daq.service.routes: runs, catalog and compare, users, protocol). OpenAPI at
/docs with `serve --api-docs`.

A user's heavy request never takes what the test and its abort need: abort has threads of its own,
catalog queries run in worker processes (rig_daq.store.query_pool) and exports, reports and
comparisons are bounded per user and in all (429 past it); the streams and /rig are async.

No `from __future__ import annotations` here: FastAPI reads these annotations at run time.
"""

import asyncio
from contextlib import asynccontextmanager
from typing import Annotated, Any

from fastapi import Depends, FastAPI, HTTPException, Request, status
from fastapi.responses import JSONResponse
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from fastapi.staticfiles import StaticFiles

from rig_daq import __version__
from rig_daq.live import encode
from rig_daq.protocol import RequestError
from rig_daq.record import NotARunFolder, RunNotReadable, RunStillRunning

from .access import FAILURES_ALLOWED, OPEN, RULES, AuditLog, SignInGuard
from .headers import Audited, SecurityHeaders
from .limits import BodyLimit
from .manager import Busy, RunManager
from .routes import catalog as catalog_routes
from .routes import plans as plans_routes
from .routes import protocol as protocol_routes
from .routes import runs as runs_routes
from .routes import users as users_routes
from .routes.context import Service
from .routes.protocol import STATIC
from .users import Directory, User

BEARER = HTTPBearer(auto_error=False)


class JsonAnswer(JSONResponse):
    """Every answer encoded as the streams are (rig_daq.live.encode: NaN as null, orjson)."""

    def render(self, content: Any) -> bytes:
        return encode(content)


def create_app(manager: RunManager, users: Directory | str, warnings: list[str] | None = None,
               failed_sign_ins: int = FAILURES_ALLOWED, api_docs: bool = False) -> FastAPI:
    """``users``: who a token is (a bare string: the one service token, an admin); ``warnings``:
    said in /health (plain HTTP beyond loopback); ``failed_sign_ins`` a minute from one address
    before its wrong tokens get 429 (a right one never does); ``api_docs``: /docs, /redoc and
    /openapi.json served (off by default: only /health and the page answer without a token)."""
    directory = Directory(None, users) if isinstance(users, str) else users
    guard, audit = SignInGuard(failed_sign_ins), AuditLog(manager.data_dir / "audit.jsonl")
    service = Service(manager, directory, warnings)

    async def signed_in(request: Request,
                        credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(BEARER)]) -> User | None:
        """The one check, read from access.ACCESS by the route's method and path."""
        route = request.scope.get("route")
        method = "GET" if request.method == "HEAD" else request.method
        role = RULES[(method, route.path)]   # a route missing from the table fails loudly (tests/service/test_access)
        if role == OPEN:
            return None
        address = request.client.host if request.client else "unknown"
        # a right token is always taken: the lockout slows a guesser, never a user (nor their abort)
        user = directory.who(credentials.credentials) if credentials is not None else None
        if user is None:
            wait = guard.blocked_for_s(address)
            if wait > 0:
                raise HTTPException(429, f"too many failed sign-ins from {address}: try again in {wait:.0f} s",
                                    headers={"Retry-After": str(int(wait) + 1)})
            if credentials is not None:   # a token that is no one's: a failed sign-in (none at all is not one)
                guard.failed(address)
            raise HTTPException(status.HTTP_401_UNAUTHORIZED, "missing or wrong bearer token",
                                headers={"WWW-Authenticate": "Bearer"})
        request.state.user, request.state.token = user, credentials.credentials
        if not user.may(role):
            raise HTTPException(403, f"{user.name} is a {user.role}: {method} {route.path} needs {role} or above")
        return user

    @asynccontextmanager
    async def lifespan(app: FastAPI):  # noqa: ANN202
        yield
        # the server is going (SIGTERM, Ctrl-C): a running test stops the rig safely before it does
        stopped = await asyncio.to_thread(manager.shutdown, "the service was stopped (SIGTERM or Ctrl-C)")
        if stopped is not None:
            print(f"rig-daq serve: run {stopped['id']} stopped safely: {stopped.get('outcome')}", flush=True)
        await asyncio.to_thread(manager.close)
        service.close()

    docs = {} if api_docs else {"docs_url": None, "redoc_url": None, "openapi_url": None}
    app = FastAPI(title="rig-daq", version=__version__, lifespan=lifespan, dependencies=[Depends(signed_in)],
                  default_response_class=JsonAnswer, **docs,
                  description="Rolling-road brake test rig: alpine-braking tests over HTTP. Every endpoint but "
                              "/health and the dashboard page (`/`, `/static`) needs `Authorization: Bearer "
                              "<token>`; what each role may call is README's table (rig_daq.service.access).")
    app.state.queries = service.queries   # closed with the app (a test's server without a lifespan too)
    app.add_middleware(BodyLimit)
    app.add_middleware(Audited, audit=audit)
    app.add_middleware(SecurityHeaders)

    @app.exception_handler(RunNotReadable)
    async def unreadable_run(request: Request, exc: RunNotReadable) -> JSONResponse:
        """A run that cannot be read as asked, named by the run's folder (not the server's path): 409 while
        it runs, 404 for no run folder, 422 for a file missing or damaged by hand."""
        code = 409 if isinstance(exc, RunStillRunning) else 404 if isinstance(exc, NotARunFolder) else 422
        return JsonAnswer({"detail": exc.short}, status_code=code)

    @app.exception_handler(RequestError)
    async def refused(request: Request, exc: RequestError) -> JSONResponse:
        """A request the rig cannot run: the reasons as ever, and each by its field for a form."""
        return JsonAnswer({"detail": str(exc), "fields": exc.fields}, status_code=422)

    @app.exception_handler(Busy)
    async def busy(request: Request, exc: Busy) -> JSONResponse:
        """A second test while one runs, however it was asked for (a wheel and power, or a plan's cell)."""
        return JsonAnswer({"detail": str(exc)}, status_code=409)

    for area in (protocol_routes, users_routes, runs_routes, catalog_routes, plans_routes):
        area.add_routes(app, service)
    app.mount("/static", StaticFiles(directory=STATIC), name="static")
    return app
