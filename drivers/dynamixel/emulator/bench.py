"""The physical bus the emulated servos sit on: what the wire and the USB adapter add to every
transfer (drivers.dynamixel.emulator.bus)."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class Bench:
    """The physical bus: what the wire and the adapter add to every transfer."""

    baudrate: int = 1_000_000
    latency_timer_ms: float = 1.0       # the adapter's; an FTDI ships with 16
    return_delay_us: int = 500          # every servo's Return Delay Time at power-on
    garble_rate: float = 0.0            # per reply byte: one bit flipped
    loss_rate: float = 0.0              # per reply: never sent
    seed: int = 0

    def wire_s(self, nbytes: int) -> float:
        return nbytes * 10.0 / self.baudrate

    def delivered_at(self, t_s: float) -> float:
        """When bytes complete at t_s reach the host: the next latency-timer boundary."""
        tick = self.latency_timer_ms / 1e3
        return math.ceil(t_s / tick) * tick if tick > 0 else t_s
