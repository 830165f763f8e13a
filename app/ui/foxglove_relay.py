"""The Foxglove live view beyond loopback, behind the app's token.

foxglove-sdk's WebSocket server (0.30) has no token, password or origin check: on an interface
other than loopback anyone who reached its port would see the camera. So when the app serves
beyond loopback (--host), the SDK's server stays on 127.0.0.1 (an ephemeral port) and this relay
listens on the operator's host and port: a connection whose upgrade request carries the app's
token (`ws://HOST:PORT/?token=...`, as the app's own URL does) is passed through byte for byte;
any other is answered 403 and closed. Written here because no library relays WebSockets with
a token check in a few lines; it reads only the request's head (at most 16 kB, within 5 s) and
then copies bytes both ways.
"""

from __future__ import annotations

import selectors
import socket
import socketserver
import threading

from app.ui.web_access import AccessPolicy

HEAD_LIMIT_BYTES = 16 * 1024
HEAD_TIMEOUT_S = 5.0
MAX_CONNECTIONS = 8            # Foxglove clients at once (each holds a thread)


class _Server(socketserver.ThreadingTCPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, address, relay: FoxgloveRelay):
        self.address_family = socket.AF_INET6 if ":" in address[0] else socket.AF_INET
        self.relay = relay
        super().__init__(address, _Handler)


class _Handler(socketserver.BaseRequestHandler):
    def handle(self) -> None:
        self.server.relay._serve(self.request)


class FoxgloveRelay:
    """Listens on (host, port); passes connections that carry policy's token to the SDK's
    server on 127.0.0.1:upstream_port. close() stops it."""

    def __init__(self, host: str, port: int, upstream_port: int, policy: AccessPolicy):
        self.policy = policy
        self.upstream_port = upstream_port
        self.refused = 0
        self._slots = threading.BoundedSemaphore(MAX_CONNECTIONS)
        self._server = _Server((host, port), self)
        self.port = self._server.server_address[1]
        self._thread = threading.Thread(target=self._server.serve_forever,
                                        name="foxglove-relay", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._server.shutdown()
        self._server.server_close()

    def _serve(self, client: socket.socket) -> None:
        if not self._slots.acquire(blocking=False):
            _refuse(client, "503 Service Unavailable", "too many Foxglove connections")
            return
        try:
            head = _read_head(client)
            reason = "no request" if head is None else self._refusal(head)
            if reason is not None:
                self.refused += 1
                _refuse(client, "403 Forbidden", reason)
                return
            with socket.create_connection(("127.0.0.1", self.upstream_port), 5.0) as upstream:
                upstream.sendall(head)
                client.settimeout(None)
                upstream.settimeout(None)
                _pump(client, upstream)
        except OSError:
            pass                      # a client gone, or the upstream server stopped
        finally:
            self._slots.release()

    def _refusal(self, head: bytes) -> str | None:
        lines = head.decode("latin-1").split("\r\n")
        parts = lines[0].split(" ")
        if len(parts) != 3 or parts[0] != "GET":
            return "not a WebSocket request"
        headers = {}
        for line in lines[1:]:
            key, _, value = line.partition(":")
            headers[key.strip().title()] = value.strip()
        if self.policy.token is not None and not self.policy.token_given(headers, parts[1]):
            return "the live view needs the app's token: ws://HOST:PORT/?token=..."
        return None


def _read_head(client: socket.socket) -> bytes | None:
    """The request's head through its blank line (with whatever came after it), or None."""
    client.settimeout(HEAD_TIMEOUT_S)
    data = b""
    while b"\r\n\r\n" not in data:
        chunk = client.recv(4096)
        if not chunk or len(data) + len(chunk) > HEAD_LIMIT_BYTES:
            return None
        data += chunk
    return data


def _refuse(client: socket.socket, status: str, reason: str) -> None:
    body = (reason + "\n").encode()
    try:
        client.sendall(f"HTTP/1.1 {status}\r\nContent-Type: text/plain\r\nContent-Length: "
                       f"{len(body)}\r\nConnection: close\r\n\r\n".encode() + body)
        # Closed with the client's bytes unread, the socket would answer with a reset, which
        # can discard the answer before the client reads it: end our side, drain a little.
        client.shutdown(socket.SHUT_WR)
        client.settimeout(0.5)
        for _ in range(16):
            if not client.recv(4096):
                break
    except OSError:
        pass


def _pump(a: socket.socket, b: socket.socket) -> None:
    """Copy bytes both ways until either side closes."""
    with selectors.DefaultSelector() as sel:
        sel.register(a, selectors.EVENT_READ, b)
        sel.register(b, selectors.EVENT_READ, a)
        while True:
            for key, _ in sel.select():
                data = key.fileobj.recv(65536)
                if not data:
                    return
                key.data.sendall(data)
