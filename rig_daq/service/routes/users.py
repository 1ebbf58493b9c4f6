"""Who is signed in, and the users file (admins): /whoami, /users.

No `from __future__ import annotations` here: FastAPI reads these annotations at run time.
"""

from typing import Any, Literal

from fastapi import FastAPI, HTTPException, Request
from pydantic import BaseModel, Field

from ..access import allowed
from ..users import ROLES, UsersError
from .context import Service


class NewUser(BaseModel):
    name: str = Field(description="1–64 letters, digits, _ . @ -")
    role: Literal[ROLES]


def add_routes(api: FastAPI, service: Service) -> None:
    """This area's routes on the app (on it, not an included router: the sign-in reads each route's path)."""
    directory = service.directory

    @api.get("/whoami")
    async def whoami(request: Request) -> dict[str, Any]:
        """The signed-in user, and whether the table lets them start a test (the page's start form)."""
        user = request.state.user
        return {"name": user.name, "role": user.role, "may_start": allowed(user, "POST", "/runs")}

    @api.get("/users")
    def list_users() -> list[dict[str, str]]:
        return _users(lambda f: f.list())

    @api.post("/users", status_code=201)
    def add_user(body: NewUser) -> dict[str, str]:
        """A new user; its token is in this answer and nowhere else."""
        return {"name": body.name, "role": body.role, "token": _users(lambda f: f.add(body.name, body.role))}

    @api.delete("/users/{name}")
    def remove_user(name: str) -> dict[str, str]:
        _users(lambda f: f.remove(name))
        return {"removed": name}

    @api.post("/users/{name}/token")
    def new_token(name: str) -> dict[str, str]:
        return {"name": name, "token": _users(lambda f: f.new_token(name))}

    def _users(change: Any) -> Any:
        if directory.file is None:
            raise HTTPException(409, "this service has no users file: start it with --users FILE")
        try:
            return change(directory.file)
        except UsersError as exc:
            raise HTTPException(422, str(exc)) from None
        finally:
            directory.changed()

