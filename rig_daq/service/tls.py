"""HTTPS through uvicorn's own TLS: the certificate and key are checked at start — they must load
as a pair (Python's ssl) and the certificate must be valid now (read with cryptography) — so a
wrong file is refused naming it, not found by the first browser."""

from __future__ import annotations

import ipaddress
import ssl
from datetime import UTC, datetime
from pathlib import Path


def check_pair(cert: str | Path, key: str | Path) -> datetime:
    """ValueError naming the file when the pair cannot serve; else when the certificate expires."""
    from cryptography import x509

    cert, key = Path(cert), Path(key)
    for path, what in ((cert, "certificate"), (key, "key")):
        if not path.is_file():
            raise ValueError(f"TLS {what} {path}: no such file")
    try:
        ssl.create_default_context(ssl.Purpose.CLIENT_AUTH).load_cert_chain(cert, key)
    except ssl.SSLError as exc:
        raise ValueError(f"TLS certificate {cert} and key {key} do not make a pair ({exc.reason or exc})") from None
    try:
        certificate = x509.load_pem_x509_certificate(cert.read_bytes())
    except ValueError as exc:
        raise ValueError(f"TLS certificate {cert}: not a PEM certificate ({exc})") from None
    now = datetime.now(UTC)
    if certificate.not_valid_after_utc <= now:
        raise ValueError(f"TLS certificate {cert} expired on {certificate.not_valid_after_utc:%Y-%m-%d %H:%M} UTC")
    if certificate.not_valid_before_utc > now:
        raise ValueError(f"TLS certificate {cert} is valid only from {certificate.not_valid_before_utc:%Y-%m-%d} UTC")
    return certificate.not_valid_after_utc


def loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
