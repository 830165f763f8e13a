"""The live view's relay beyond loopback (app.ui.foxglove_relay), against a plain TCP upstream
that answers what it got: the token checked in the request, the bytes passed both ways as they
are, the clients it cannot take told so."""

import socket
import threading

import pytest

from app.ui.foxglove_relay import HEAD_LIMIT_BYTES, MAX_CONNECTIONS, FoxgloveRelay
from app.ui.web_access import AccessPolicy

TOKEN = "s3cret-token"


@pytest.fixture
def relay():
    """A relay on 127.0.0.1 (standing in for --host) to an upstream that echoes each chunk
    upper-cased, as long as the client keeps the connection."""
    upstream = socket.create_server(("127.0.0.1", 0))
    halt = threading.Event()

    def echo(conn):
        with conn:
            while chunk := conn.recv(65536):
                conn.sendall(chunk.upper())

    def accept():
        while not halt.is_set():
            try:
                conn, _ = upstream.accept()
            except OSError:
                return
            threading.Thread(target=echo, args=(conn,), daemon=True).start()

    threading.Thread(target=accept, daemon=True).start()
    # A policy beyond loopback (it has a token); the relay itself listens where it is told.
    r = FoxgloveRelay("127.0.0.1", 0, upstream.getsockname()[1],
                      AccessPolicy("0.0.0.0", TOKEN))
    yield r
    r.close()
    halt.set()
    upstream.close()


def request(path: str) -> bytes:
    return (f"GET {path} HTTP/1.1\r\nHost: robot:8765\r\nUpgrade: websocket\r\n"
            "Connection: Upgrade\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n").encode()


def refusal(port: int, data: bytes) -> bytes:
    """What the relay answers data with, to its closing of the connection."""
    with socket.create_connection(("127.0.0.1", port), 5) as s:
        s.sendall(data)
        got = b""
        while chunk := s.recv(65536):
            got += chunk
        return got


def test_with_the_token_the_bytes_pass_both_ways(relay):
    with socket.create_connection(("127.0.0.1", relay.port), 5) as s:
        head = request(f"/?token={TOKEN}")
        s.sendall(head)
        got = b""
        while len(got) < len(head):
            got += s.recv(65536)
        assert got == head.upper()                 # the request as it came, to the upstream
        frame = bytes(range(256)) * 40             # any bytes, a WebSocket frame's included
        s.sendall(frame)
        back = b""
        while len(back) < len(frame):
            back += s.recv(65536)
        assert back == frame.upper()
    assert relay.refused == 0


@pytest.mark.parametrize("path", ["/", "/?token=wrong", f"/?tok={TOKEN}"])
def test_without_the_token_it_is_403_and_nothing_reaches_the_server(relay, path):
    got = refusal(relay.port, request(path))
    assert got.startswith(b"HTTP/1.1 403 Forbidden") and b"token" in got
    assert relay.refused == 1


def test_a_head_too_long_or_not_a_get_is_refused(relay):
    assert refusal(relay.port, b"POST /?token=x HTTP/1.1\r\n\r\n").startswith(b"HTTP/1.1 403")
    long = b"GET /?token=" + TOKEN.encode() + b" HTTP/1.1\r\nX: " + b"a" * HEAD_LIMIT_BYTES
    assert refusal(relay.port, long + b"\r\n\r\n").startswith(b"HTTP/1.1 403")


def test_clients_beyond_its_limit_are_told_so(relay):
    held = []
    try:
        for _ in range(MAX_CONNECTIONS):
            s = socket.create_connection(("127.0.0.1", relay.port), 5)
            s.sendall(request(f"/?token={TOKEN}"))
            s.recv(65536)                          # through: it holds a slot
            held.append(s)
        got = refusal(relay.port, request(f"/?token={TOKEN}"))
        assert got.startswith(b"HTTP/1.1 503")
    finally:
        for s in held:
            s.close()
