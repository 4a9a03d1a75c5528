"""
Who may talk to the teaching server (:mod:`sb3_cair.human.server`): the loopback names it answers by default,
the refusal of other addresses unless asked for, the token's comparison, and the headers every HTTP response
carries (no framing, no sniffing, no referrer, no caching, a default-deny Content-Security-Policy).
"""

from __future__ import annotations

import hmac
import ipaddress
import socket
from typing import Any, ClassVar

LOOPBACK = "127.0.0.1"
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "::1")


def is_loopback(host: str) -> bool:
    """Whether ``host`` (an address or ``localhost``) is this machine's loopback."""
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


def check_remote(host: str, allow_remote: bool) -> None:
    """Refuse a non-loopback ``host`` unless ``allow_remote`` (ValueError, saying what to do)."""
    if not is_loopback(host) and not allow_remote:
        raise ValueError(
            f"Listening on {host!r} lets other machines reach the teaching page: pass allow_remote=True "
            "(--listen-anywhere on the command line); every request still needs the session's token."
        )


def machine_names() -> list[str]:
    """This machine's name and the addresses it resolves to (the names a remote page may use)."""
    name = socket.gethostname()
    try:
        addresses = socket.gethostbyname_ex(name)[2]
    except OSError:
        addresses = []
    return [name, socket.getfqdn(), *addresses]


def token_matches(candidate: Any, token: str) -> bool:
    """Constant-time comparison that is False (never an error) for a non-string or non-ASCII candidate."""
    if not isinstance(candidate, str):
        return False
    return hmac.compare_digest(candidate.encode("utf-8", "surrogatepass"), token.encode("utf-8"))


class SecurityHeaders:
    """ASGI middleware: anti-framing and no-sniffing headers on every HTTP response (refusals included)."""

    HEADERS: ClassVar[list[tuple[bytes, bytes]]] = [
        (b"x-frame-options", b"DENY"),
        (b"x-content-type-options", b"nosniff"),
        (b"referrer-policy", b"no-referrer"),
        (b"cache-control", b"no-store"),
    ]

    def __init__(self, app: Any):
        self.app = app

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_with_headers(message: dict) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                names = {name.lower() for name, _ in headers}
                headers += [(name, value) for name, value in self.HEADERS if name not in names]
                if b"content-security-policy" not in names:
                    headers.append((b"content-security-policy", b"default-src 'none'; frame-ancestors 'none'"))
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, send_with_headers)
