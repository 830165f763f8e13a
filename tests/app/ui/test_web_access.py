"""Who may reach the app: no page from another origin, a token beyond loopback, one operator at
a time, and the operator's disconnect holds the robot."""

import http.client
import time

import pytest
import websockets.sync.client
from websockets.exceptions import InvalidStatus

from app.config import load_config
from app.control.loop import Mode
from app.ui.operator_app import OperatorApp
from tests.app.ui.browser import (
    PAGE_MS,
    H,
    W,
    browser_pages,
    click_pixel,
    take_control,
    wait_until_streaming,
)
from tests.app.waiting import wait_for

SUBPROTOCOL = ["viser-v1.1.1"]


@pytest.fixture
def app():
    app = OperatorApp(load_config(None), port=0)
    yield app
    app.close()


def ws(port, **headers):
    return websockets.sync.client.connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOL,
                                          open_timeout=10, **headers)


def test_a_websocket_from_a_foreign_origin_is_refused(app):
    for origin in ("http://evil.example", f"http://attacker.test:{app.port}",
                   "http://192.168.1.5:8080"):
        with pytest.raises(InvalidStatus) as refused:
            ws(app.port, origin=origin)
        assert refused.value.response.status_code == 403
        assert b"origin" in refused.value.response.body
    for origin in (f"http://127.0.0.1:{app.port}", f"http://localhost:{app.port}"):
        ws(app.port, origin=origin).close()            # this app's own page is welcome


def test_beyond_loopback_every_request_needs_the_token():
    # 127.0.0.2 is on this machine but is no loopback name: the app treats it as a network
    # address, so the token is required.
    app = OperatorApp(load_config(None), host="127.0.0.2", port=0)
    try:
        token = app.access.token
        assert token and app.url.endswith(f"/?token={token}")
        conn = http.client.HTTPConnection("127.0.0.2", app.port, timeout=10)
        conn.request("GET", "/")
        assert conn.getresponse().status == 403
        conn.request("GET", "/?token=wrong")
        assert conn.getresponse().status == 403
        conn.request("GET", f"/?token={token}")
        page = conn.getresponse()
        page.read()
        assert page.status == 200
        cookie = page.getheader("Set-Cookie").split(";")[0]
        url = f"ws://127.0.0.2:{app.port}"
        with pytest.raises(InvalidStatus):
            websockets.sync.client.connect(url, subprotocols=SUBPROTOCOL, open_timeout=10)
        websockets.sync.client.connect(url, subprotocols=SUBPROTOCOL, open_timeout=10,
                                       additional_headers={"Cookie": cookie}).close()
    finally:
        app.close()


def test_one_operator_and_its_disconnect_holds_the_robot(app):
    holds = []
    actuator = app.devices.actuator
    real_hold = actuator.hold

    def timed_hold():
        holds.append(time.monotonic())
        return real_hold()

    actuator.hold = timed_hold
    seen_gone = []
    real_gone = app.runtime.client_gone

    def timed_gone(client_id):
        seen_gone.append(time.monotonic())
        return real_gone(client_id)

    app.runtime.client_gone = timed_gone
    with browser_pages(app.url, 2, W, H) as (first, second):
        wait_until_streaming(first, app, clients=2)
        take_control(first, app)
        operator = app.runtime.operator
        click_pixel(first, app, 700, 430)
        # The other client sees the app read-only: its Start does nothing.
        second.get_by_role("button", name="Start").click()
        second.get_by_text("Read-only").first.wait_for(timeout=PAGE_MS)
        time.sleep(0.5)
        assert app.thread.latest().record.mode is Mode.IDLE
        first.get_by_role("button", name="Start").click()
        assert wait_for(lambda: app.thread.latest().record.mode is Mode.RUNNING, 30)
        # Control does not pass while the robot moves.
        second.get_by_role("button", name="Take control").click()
        second.get_by_text("Not taken").first.wait_for(timeout=PAGE_MS)
        assert app.runtime.operator == operator
        holds.clear()
        closed = time.monotonic()
        first.context.close()                     # the operator's browser goes away
        assert wait_for(lambda: holds, 30)
        period = 1.0 / app.cfg.controller.rate_hz
        # From the server seeing the disconnect to the hold: the app's part, out of band.
        assert seen_gone and holds[0] - seen_gone[0] < period
        # End to end it also holds Chromium's teardown of the page (81 ms on a quiet machine),
        # which a loaded machine stretches.
        print(f"disconnect seen -> hold: {(holds[0] - seen_gone[0]) * 1e3:.2f} ms; "
              f"browser closed -> hold: {(holds[0] - closed) * 1e3:.1f} ms")
        assert holds[0] - closed < 5.0
        assert app.runtime.operator is None
        assert wait_for(lambda: app.thread.latest().record.mode is Mode.HOLDING, 30)
        second.get_by_text("disconnected: the robot holds").first.wait_for(timeout=PAGE_MS)
        take_control(second, app)                  # the robot stands: control passes
