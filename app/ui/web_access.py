"""Who may reach the app's web server: no web page from another origin, and, when the app listens
beyond this machine, nobody without the token printed at start-up (as Jupyter does).

viser 1.1 serves its websocket without an Origin check and has no hook for one (its serve() call
passes no `origins`). So the server is constructed while websockets' serve(), as viser's
infra module sees it, is wrapped: our check runs first in websockets' process_request, for the
page and for the websocket upgrade alike, and answers 403 with the reason. Nothing else of
websockets or viser changes.

Rules:
- an Origin header (every browser sends one on a websocket) must name this server: a loopback
  name when the app listens on loopback (so a DNS-rebinding page that calls itself something
  else is refused), or the Host the request came to when it listens on other addresses;
- beyond loopback, every request needs the token: `?token=...` on the page (which then sets a
  cookie) or that cookie on later requests and on the websocket.
"""

from __future__ import annotations

import hmac
import http
import secrets
import threading
import urllib.parse
from dataclasses import dataclass

import viser
import viser.infra._infra as viser_infra
import websockets
import websockets.asyncio.server
from websockets.datastructures import Headers
from websockets.http11 import Response

LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")
COOKIE = "shapeservo_token"


@dataclass
class AccessPolicy:
    host: str                       # the address the server listens on
    token: str | None = None        # required when host is not loopback

    @property
    def loopback(self) -> bool:
        return self.host in LOOPBACK_HOSTS

    def refusal(self, headers, path: str) -> str | None:
        """Why a request is refused, or None."""
        origin = headers.get("Origin")
        if origin is not None:
            parsed = urllib.parse.urlsplit(origin)
            name = (parsed.hostname or "").strip("[]")
            if self.loopback:
                if name not in LOOPBACK_HOSTS:
                    return f"origin {origin} is not this app: refused"
            else:
                request_host = urllib.parse.urlsplit(f"//{headers.get('Host', '')}").hostname
                if name != (request_host or "").strip("[]"):
                    return f"origin {origin} is not this app: refused"
        if self.token is not None and not self.token_given(headers, path):
            return "this app needs its token: open the URL with ?token=... printed at start-up"
        return None

    def token_given(self, headers, path: str) -> bool:
        return any(hmac.compare_digest(t, self.token) for t in self._tokens(headers, path))

    def _tokens(self, headers, path: str) -> list[str]:
        found = urllib.parse.parse_qs(urllib.parse.urlsplit(path).query).get("token", [])
        for header in headers.get_all("Cookie") if hasattr(headers, "get_all") else []:
            for part in header.split(";"):
                key, _, value = part.strip().partition("=")
                if key == COOKIE:
                    found.append(value)
        return found

    def cookie_to_set(self, headers, path: str) -> str | None:
        """The Set-Cookie header for a page opened with a valid ?token=."""
        if self.token is None:
            return None
        query = urllib.parse.parse_qs(urllib.parse.urlsplit(path).query).get("token", [])
        if any(hmac.compare_digest(t, self.token) for t in query):
            return f"{COOKIE}={self.token}; HttpOnly; SameSite=Strict; Path=/"
        return None


def new_token() -> str:
    return secrets.token_urlsafe(24)


class _Overlay:
    """A module as viser's infra sees it, with some attributes replaced."""

    def __init__(self, real, **replaced):
        self._real, self._replaced = real, replaced

    def __getattr__(self, name):
        if name in self._replaced:
            return self._replaced[name]
        return getattr(self._real, name)


_construct_lock = threading.Lock()
_pending: list[AccessPolicy] = []


def _guarded_serve(handler, *args, process_request=None, **kwargs):
    policy = _pending[-1] if _pending else None
    if policy is None:
        return websockets.asyncio.server.serve(handler, *args,
                                               process_request=process_request, **kwargs)

    def checked(connection, request):
        why = policy.refusal(request.headers, request.path)
        if why is not None:
            return Response(http.HTTPStatus.FORBIDDEN, "Forbidden",
                            Headers({"Content-Type": "text/plain"}), (why + "\n").encode())
        response = None if process_request is None else process_request(connection, request)
        cookie = policy.cookie_to_set(request.headers, request.path)
        if response is not None and cookie is not None:
            response.headers["Set-Cookie"] = cookie
        return response

    return websockets.asyncio.server.serve(handler, *args, process_request=checked, **kwargs)


def guarded_server(policy: AccessPolicy, **kwargs) -> viser.ViserServer:
    """A viser.ViserServer whose page and websocket follow the policy."""
    with _construct_lock:
        if not isinstance(viser_infra.websockets, _Overlay):
            viser_infra.websockets = _Overlay(websockets, asyncio=_Overlay(
                websockets.asyncio, server=_Overlay(websockets.asyncio.server,
                                                    serve=_guarded_serve)))
        _pending.append(policy)
        try:
            return viser.ViserServer(host=policy.host, **kwargs)
        finally:
            _pending.pop()
