"""Sending one message to one target: e-mail through the lab's SMTP server (smtplib), a chat webhook
as an HTTP POST of JSON with a `text` field (httpx). Each returns None when the server took it, else
the reason in words; none raises, and each waits at most the SMTP timeout."""

from __future__ import annotations

import os
import smtplib
import ssl
import stat
from email.message import EmailMessage
from pathlib import Path
from typing import Any

import httpx

from rig_daq.config import NotifyConfig

from .outbox import Message


def send(target: str, message: Message, config: NotifyConfig) -> str | None:
    try:
        if target.startswith("mailto:"):
            return _mail(target.removeprefix("mailto:"), message, config)
        return _webhook(target, message, config)
    except Exception as exc:   # a server's or a library's error of any kind: the outbox tries again later
        return f"{type(exc).__name__}: {exc}"


def _webhook(url: str, message: Message, config: NotifyConfig) -> str | None:
    body: dict[str, Any] = {"text": message.text, **message.fields}
    # streamed: only the status and the start of what the server says are read, however much it sends
    with httpx.stream("POST", url, json=body, timeout=config.smtp.timeout_s) as response:
        if response.status_code < 300:
            return None
        said = next(response.iter_bytes(200), b"")[:200].decode("utf-8", "replace")
        return f"HTTP {response.status_code}: {said}"


def _password(path: Path) -> str:
    """The SMTP password, from a file only its owner may read (as the users file: POSIX)."""
    if os.name == "posix" and stat.S_IMODE(path.stat().st_mode) & 0o077:
        raise PermissionError(f"{path}: others may read the SMTP password (mode "
                              f"{stat.S_IMODE(path.stat().st_mode):04o}): chmod 600 {path}")
    return path.read_text(encoding="utf-8").strip()


def _mail(address: str, message: Message, config: NotifyConfig) -> str | None:
    smtp = config.smtp
    mail = EmailMessage()
    mail["From"], mail["To"] = smtp.from_, address
    mail["Subject"] = message.text.splitlines()[0][:200]
    mail.set_content(message.text + "\n\n" + "\n".join(f"{k}: {v}" for k, v in message.fields.items()
                                                        if v is not None) + "\n")
    context = ssl.create_default_context()
    cls = smtplib.SMTP_SSL if smtp.security == "tls" else smtplib.SMTP
    kwargs: dict[str, Any] = {"context": context} if smtp.security == "tls" else {}
    with cls(smtp.host, smtp.port, timeout=smtp.timeout_s, **kwargs) as server:
        if smtp.security == "starttls":
            server.starttls(context=context)
        if smtp.user:
            server.login(smtp.user, _password(Path(smtp.password_file)))
        refused = server.send_message(mail)
    return f"refused: {refused}" if refused else None
