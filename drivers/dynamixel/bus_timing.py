"""How long the bus's transfers take and may take (drivers.dynamixel.bus mixes it in): the
wire, the servos' return delay, the USB adapter's latency timer, the reply timeouts and the
drain after a failed transfer, and the caller's deadline for a retry."""

from __future__ import annotations

import time

# A failed transfer's late replies are waited out until the line has been quiet for the
# adapter's latency timer plus a status packet's return delay and wire time (and this margin),
# never longer than the failed transfer's own reply time. (A fixed 25-250 ms, as before, plus
# the retry filled three periods on a busy PC.)
DRAIN_MARGIN_S = 0.002
STATUS_BYTES = 15                   # a status packet with 4 bytes of data

# A USB-serial adapter (the U2D2 is an FTDI) hands received bytes to the host when its latency
# timer expires: 16 ms as it ships, 1 ms once set (see the README). Where it cannot be read
# (a pty, a pyserial URL) the shipped value is assumed.
FTDI_DEFAULT_LATENCY_MS = 16.0
DEFAULT_RETURN_DELAY_US = 500        # Return Delay Time (address 9) at its default, 250 x 2 us
TIMEOUT_MARGIN_S = 0.010             # USB frames and the host's scheduling, on top of the bus


# The udev rule shipped for it (static/udev/), and how it is installed.
UDEV_INSTALL = ("sudo cp static/udev/99-dynamixel-latency.rules /etc/udev/rules.d/ && "
                "sudo udevadm control --reload-rules && sudo udevadm trigger")

def read_latency_timer_ms(port: str) -> float | None:
    """The latency timer of a USB-serial port (/dev/ttyUSBn, or a /dev/serial/by-id link to
    one) from sysfs, in ms; None where there is none to read."""
    import os

    name = os.path.basename(os.path.realpath(port))
    try:
        with open(f"/sys/bus/usb-serial/devices/{name}/latency_timer") as fh:
            return float(fh.read().strip())
    except (OSError, ValueError):
        return None


class BusTiming:
    """Of a DynamixelBus: its baudrate, latency_timer_ms (and whether it is known),
    return_delay_s, port_name and deadline_s."""

    def latency_warning(self) -> str | None:
        """What to tell the operator at start when the adapter's latency timer costs time."""
        if self.latency_timer_ms < 16.0:
            return None
        import os

        name = os.path.basename(os.path.realpath(self.port_name))
        how = (f"echo 1 | sudo tee /sys/bus/usb-serial/devices/{name}/latency_timer, or for "
               f"good: {UDEV_INSTALL}" if self.latency_timer_known else
               "set it to 1 ms, and say so with [devices.actuator] latency_timer_ms = 1")
        state = "is" if self.latency_timer_known else "is taken to be (it cannot be read)"
        return (f"the servo bus {self.port_name}: the USB adapter's latency timer {state} "
                f"{self.latency_timer_ms:g} ms, which every reply waits for: {how}")

    def wire_s(self, nbytes: int) -> float:
        return nbytes * 10.0 / self.baudrate

    def reply_timeout_s(self, request_bytes: int, reply_bytes: list[int]) -> float:
        """How long a request's replies may take: the request on the wire, each servo's return
        delay and reply in turn (half duplex), the adapter's latency timer, and a margin."""
        wire = self.wire_s(request_bytes + sum(reply_bytes))
        return (wire + len(reply_bytes) * self.return_delay_s
                + self.latency_timer_ms / 1e3) * 1.1 + TIMEOUT_MARGIN_S

    @property
    def drain_quiet_s(self) -> float:
        """The quiet that ends a drain: the latency timer, a status packet's return delay and
        wire time, a margin (3.7 ms at 1 Mbps behind a 1 ms timer, 21 ms at 57600 behind 16,
        with the default 500 us return delay)."""
        return (self.latency_timer_ms / 1e3 + self.return_delay_s + self.wire_s(STATUS_BYTES)
                + DRAIN_MARGIN_S)

    def _time_to_retry(self, expected_s: float) -> bool:
        """Whether a retry taking expected_s ends before the caller's deadline (deadline_s)."""
        return self.deadline_s is None or time.monotonic() + expected_s <= self.deadline_s
