"""The HTTP gate in front of the app: checks that need no body, done before any is read.

A pure ASGI middleware (docs/web.md "Security"), in this order:
1. Host allow-list (DNS rebinding): loopback names and addresses, plus configured hosts
   -> 400 (HTTP) or close 1008 (WebSocket).
2. On mutating requests (POST, PUT, PATCH, DELETE):
   Origin, when sent, must be this server's own origin or a configured CORS origin -> 403;
   the bearer token when one is set -> 401 (before the body is read);
   a body must be JSON (`Content-Type: application/json`) -> 415;
Bodies over the limit are FastAPI's `max_body_size` (413), checked after this gate.
Every HTTP response gets the security headers; API responses also `Cache-Control: no-store`.
"""

from __future__ import annotations

import hmac
import ipaddress
import json
from collections.abc import Awaitable, Callable, MutableMapping
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import urlsplit

from starlette.datastructures import Headers

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

MUTATING = frozenset({"POST", "PUT", "PATCH", "DELETE"})
LOOPBACK_NAMES = frozenset({"localhost", "localhost.localdomain", "ip6-localhost"})

CSP = ("default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
       "connect-src 'self'; object-src 'none'; base-uri 'none'; form-action 'self'; "
       "frame-ancestors 'none'")  # fmt: skip
# Swagger UI sets style attributes and <style> of its own: only /docs relaxes style-src
CSP_DOCS = CSP.replace("style-src 'self'", "style-src 'self' 'unsafe-inline'")
SECURITY_HEADERS = [
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"no-referrer"),
    (b"x-frame-options", b"DENY"),
    (b"cross-origin-opener-policy", b"same-origin"),
]
NO_STORE_PREFIXES = ("/api/", "/metrics", "/openapi.json")


def host_name(host_header: str) -> str | None:
    """'Example.org:8000' -> 'example.org', '[::1]:80' -> '::1'; None if malformed."""
    h = host_header.strip().lower()
    if not h:
        return None
    if h.startswith("["):
        end = h.find("]")
        if end < 0 or (h[end + 1:] and not h[end + 1:].startswith(":")):
            return None
        return h[1:end]
    name, _, port = h.partition(":")
    if port and not port.isdigit():
        return None
    return name.rstrip(".") or None


def is_loopback_name(name: str) -> bool:
    if name in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


@dataclass
class GuardConfig:
    token: bytes | None = None
    allowed_hosts: list[str] = field(default_factory=list)  # "*" allows any
    cors_origins: list[str] = field(default_factory=list)

    def host_ok(self, host_header: str) -> bool:
        if "*" in self.allowed_hosts:
            return True
        name = host_name(host_header)
        if name is None:
            return False
        return is_loopback_name(name) or name in {h.strip().lower() for h in self.allowed_hosts}

    def origin_ok(self, origin: str, host_header: str) -> bool:
        if origin in self.cors_origins or "*" in self.cors_origins:
            return True
        try:
            parts = urlsplit(origin)
        except ValueError:
            return False
        return parts.scheme in ("http", "https") and parts.netloc.lower() == host_header.lower()

    def token_ok(self, authorization: str | None) -> bool:
        if self.token is None:
            return True
        scheme, _, given = (authorization or "").partition(" ")
        if scheme.lower() != "bearer":
            return False
        return hmac.compare_digest(given.strip().encode("utf-8", "surrogateescape"), self.token)


class Guard:
    def __init__(self, app: ASGIApp, config: GuardConfig) -> None:
        self.app = app
        self.cfg = config

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers = Headers(scope=scope)
        host = headers.get("host", "")
        if scope["type"] == "websocket":
            if not self.cfg.host_ok(host):
                await send({"type": "websocket.close", "code": 1008, "reason": "host not allowed"})
                return
            await self.app(scope, receive, send)
            return
        send = self._with_headers(scope, send)
        problem = self._check(scope, headers, host)
        if problem is not None:
            await _respond(send, *problem)
            return
        await self.app(scope, receive, send)

    def _check(self, scope: Scope, headers: Headers, host: str) -> tuple | None:
        """(status, detail, extra headers) of the first failed check, else None."""
        if not self.cfg.host_ok(host):
            return 400, "host not allowed (SOCCER_ALLOWED_HOSTS)", []
        length = headers.get("content-length")
        if length is not None and (not length.isdigit() or len(length) > 18):
            return 400, "bad Content-Length", []
        if scope["method"] in MUTATING:
            origin = headers.get("origin")
            if origin is not None and not self.cfg.origin_ok(origin, host):
                return 403, "cross-origin request refused", []
            if not self.cfg.token_ok(headers.get("authorization")):
                return 401, "missing or wrong bearer token", [(b"www-authenticate", b"Bearer")]
            has_body = (length is not None and int(length) > 0) or "transfer-encoding" in headers
            ctype = headers.get("content-type", "").split(";")[0].strip().lower()
            if has_body and ctype != "application/json":
                return 415, "the body must be JSON (Content-Type: application/json)", []
        return None

    def _with_headers(self, scope: Scope, send: Send) -> Send:
        path = scope.get("path", "")
        csp = CSP_DOCS if path == "/docs" else CSP
        extra = [*SECURITY_HEADERS, (b"content-security-policy", csp.encode())]
        if path.startswith(NO_STORE_PREFIXES):
            extra.append((b"cache-control", b"no-store"))

        async def send_with_headers(msg: Message) -> None:
            if msg["type"] == "http.response.start":
                present = {k.lower() for k, _ in msg.get("headers", [])}
                msg["headers"] = [*msg.get("headers", []),
                                  *[(k, v) for k, v in extra if k not in present]]  # fmt: skip
            await send(msg)

        return send_with_headers


async def _respond(send: Send, status: int, detail: str, headers: list) -> None:
    body = json.dumps({"detail": detail}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"),
                            (b"content-length", str(len(body)).encode()), *headers]})  # fmt: skip
    await send({"type": "http.response.body", "body": body})
