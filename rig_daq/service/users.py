"""Named users of the service: the users file, its tokens' hashes, and who a bearer token is.

A token is 256 random bits (`secrets.token_urlsafe(32)`), shown once when made. The file keeps
only HMAC-SHA256(file key, token): a keyed SHA-256 is enough because a token has no structure to
guess — a slow password hash (scrypt, argon2) exists to stretch short human secrets, and would
only make every request slower. The file is JSON, written atomically with mode 0600, and refused
when its group or others may read it. The service reads it again when it changes (checked at most
once a second), so a removed user's token is refused within seconds, without a restart.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import re
import secrets
import stat
import threading
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

ROLES = ("viewer", "operator", "admin")          # each may do what the one before may, and more
NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.@-]{0,63}$")
SERVICE_TOKEN_USER = "service-token"             # RIG_DAQ_TOKEN / [service] token: an admin, as before users
RELOAD_EVERY_S = 1.0


class UsersError(ValueError):
    """A users file or a user request that cannot be used; nothing was changed."""


@dataclass(frozen=True)
class User:
    name: str
    role: str

    @property
    def label(self) -> str:
        """How run.json and events.csv name the user: "t.ndlovu (operator)"."""
        return f"{self.name} ({self.role})"

    def may(self, role: str) -> bool:
        """Whether this user has ``role`` or a higher one."""
        return ROLES.index(self.role) >= ROLES.index(role)


def _hash(key: bytes, token: str) -> str:
    return hmac.new(key, token.encode(), hashlib.sha256).hexdigest()


def _check_name(name: str) -> str:
    if not NAME.match(name):
        raise UsersError(f"user name {name!r}: 1–64 letters, digits, '_', '.', '@' or '-', starting with a letter "
                         "or digit")
    return name


def _check_role(role: str) -> str:
    if role not in ROLES:
        raise UsersError(f"unknown role {role!r}; choose from {', '.join(ROLES)}")
    return role


class UsersFile:
    """The users file on disk: read, changed and written back whole."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def read(self) -> dict[str, Any]:
        """The file's content; an empty set of users (with a new key) when there is no file yet."""
        if not self.path.exists():
            return {"version": 1, "key": secrets.token_hex(32), "users": []}
        mode = stat.S_IMODE(self.path.stat().st_mode)
        if mode & 0o077:
            raise UsersError(f"{self.path}: others may read it (mode {mode:04o}); its tokens' hashes are for the "
                             f"service alone: chmod 600 {self.path}")
        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
            users = data["users"]
            bytes.fromhex(data["key"])
            for u in users:
                _check_name(u["name"]), _check_role(u["role"]), bytes.fromhex(u["token_hmac"])
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise UsersError(f"{self.path}: not a users file rig-daq wrote ({type(exc).__name__}: {exc})") from None
        return data

    def write(self, data: dict[str, Any]) -> None:
        """Atomically (a temporary file beside it, renamed), readable by this user only."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as handle:
                json.dump(data, handle, indent=2)
                handle.write("\n")
            os.chmod(tmp, 0o600)
            os.replace(tmp, self.path)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise

    def list(self) -> list[dict[str, str]]:
        return [{"name": u["name"], "role": u["role"], "created_utc": u.get("created_utc", "")}
                for u in self.read()["users"]]

    def add(self, name: str, role: str) -> str:
        """A new user; its token (shown once)."""
        data = self.read()
        _check_name(name), _check_role(role)
        if name == SERVICE_TOKEN_USER or any(u["name"] == name for u in data["users"]):
            raise UsersError(f"user {name!r} exists already (`rig-daq users token {name}` gives it a new token)")
        token = secrets.token_urlsafe(32)
        data["users"].append({"name": name, "role": role, "token_hmac": _hash(bytes.fromhex(data["key"]), token),
                              "created_utc": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")})
        self.write(data)
        return token

    def remove(self, name: str) -> None:
        data = self.read()
        kept = [u for u in data["users"] if u["name"] != name]
        if len(kept) == len(data["users"]):
            raise UsersError(f"no user {name!r} in {self.path}")
        data["users"] = kept
        self.write(data)

    def new_token(self, name: str) -> str:
        """A new token for ``name``; the old one is dead from now on."""
        data = self.read()
        for u in data["users"]:
            if u["name"] == name:
                token = secrets.token_urlsafe(32)
                u["token_hmac"] = _hash(bytes.fromhex(data["key"]), token)
                self.write(data)
                return token
        raise UsersError(f"no user {name!r} in {self.path}")


class Directory:
    """Who a bearer token is, for the service: the users file (re-read when it changes) and the
    old single token as an admin."""

    def __init__(self, users_file: str | Path | None, service_token: str | None = None) -> None:
        self.file = UsersFile(users_file) if users_file is not None else None
        self.service_token = service_token
        self._lock = threading.Lock()
        self._key, self._by_hash = b"", {}
        self._seen: tuple[int, int, int] | None = None   # inode, mtime, size: a replaced file is a new inode
        self._checked = -1e9
        self._load()   # UsersError at start: the service refuses to start, naming the file

    def _load(self) -> None:
        if self.file is None or not self.file.path.exists():
            self._key, self._by_hash, self._seen = b"", {}, None
            return
        st = self.file.path.stat()
        data = self.file.read()
        self._key = bytes.fromhex(data["key"])
        self._by_hash = {u["token_hmac"]: User(u["name"], u["role"]) for u in data["users"]}
        self._seen = (st.st_ino, st.st_mtime_ns, st.st_size)

    def _fresh(self) -> None:
        """Read the file again if it changed (at most once a second); a file spoiled meanwhile keeps
        the users as they were, and says so on stderr."""
        now = time.monotonic()
        if self.file is None or now - self._checked < RELOAD_EVERY_S:
            return
        with self._lock:
            self._checked = now
            try:
                st = self.file.path.stat()
                seen = (st.st_ino, st.st_mtime_ns, st.st_size)
            except FileNotFoundError:
                seen = None
            if seen != self._seen:
                try:
                    self._load()
                except (UsersError, OSError) as exc:
                    print(f"rig-daq serve: users file not re-read: {exc}", flush=True)

    def changed(self) -> None:
        """The file was changed here: read it at the next question, not a second later."""
        self._checked = -1e9

    def who(self, token: str) -> User | None:
        self._fresh()
        if self.service_token and secrets.compare_digest(token.encode(), self.service_token.encode()):
            return User(SERVICE_TOKEN_USER, "admin")
        if not self._key:
            return None
        return self._by_hash.get(_hash(self._key, token))

    def still(self, user: User, token: str) -> bool:
        """Whether ``token`` is still ``user``'s (an open stream's check)."""
        return self.who(token) == user

    @property
    def empty(self) -> bool:
        """No one can sign in: no service token and no user in the file."""
        return not self.service_token and not self._by_hash
