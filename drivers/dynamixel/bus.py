"""A Dynamixel Protocol 2.0 bus (X-series servos, e.g. behind a U2D2) through ROBOTIS' own
dynamixel-sdk, which runs on pyserial.

Every transfer that expects a reply is retried once; a second failure, a status packet with an
error, or the hardware-alert bit raises DeviceError naming the servo. One lock serialises the
bus, so that the tendon actuator, the gripper on the same bus, and a Stop from another thread
never interleave packets.
"""

from __future__ import annotations

import threading
import time

from drivers.dynamixel.bus_timing import (  # noqa: F401 - part of this module's API
    DEFAULT_RETURN_DELAY_US,
    FTDI_DEFAULT_LATENCY_MS,
    BusTiming,
    read_latency_timer_ms,
)

# The control table lives in its own module; its names are re-exported here, where the
# drivers have always imported them.
from drivers.dynamixel.control_table import (  # noqa: F401
    ALERT_BIT,
    BUS_WATCHDOG,
    EXTENDED_POSITION_MODE,
    FIRMWARE_VERSION,
    GOAL_POSITION,
    HARDWARE_ERROR_STATUS,
    MODEL_NAMES,
    MODEL_NUMBER,
    OPERATING_MODE,
    POSITION_MODE,
    PRESENT_POSITION,
    PROFILE_VELOCITY,
    STATUS_ERRORS,
    TICKS_PER_TURN,
    TORQUE_ENABLE,
    WATCHDOG_EXPIRED,
    WATCHDOG_UNIT_S,
    describe_hardware_error,
    to_bytes,
    to_signed,
)
from drivers.interfaces import DeviceError

# How long a rebooted servo may take to answer again (the emulator's boot: 0.3 s).
REBOOT_WAIT_S = 2.0
READ_POLL_S = 0.001
# Status packet layout (Protocol 2.0, after the SDK removed the byte stuffing).
_PKT_ID, _PKT_LENGTH_L, _PKT_LENGTH_H, _PKT_ERROR, _PKT_PARAMETER0 = 4, 5, 6, 8, 8


class NoReply(DeviceError):
    """A servo did not answer in time, or its answer did not parse: what a noisy bus does now
    and then (the caller may try again, or hold and count it)."""


class HardwareAlert(DeviceError):
    """A servo flags a hardware error (the alert bit of its status packets)."""

    def __init__(self, servo: int, message: str):
        super().__init__(message)
        self.servo = servo


def import_sdk():
    """dynamixel_sdk, imported only when a Dynamixel device is configured."""
    try:
        import dynamixel_sdk
    except ImportError as exc:
        raise DeviceError("the Dynamixel driver needs ROBOTIS' dynamixel-sdk: "
                          "pip install -e '.[dynamixel]'") from exc
    return dynamixel_sdk


class DynamixelBus(BusTiming):
    """One serial port with X-series servos on it. `port` is a device path or a pyserial URL."""

    def __init__(self, port: str, baudrate: int, latency_timer_ms: float | None = None,
                 return_delay_us: float = DEFAULT_RETURN_DELAY_US):
        """latency_timer_ms: the USB adapter's (None: read from sysfs, else the FTDI default
        of 16 ms); return_delay_us: every servo's Return Delay Time."""
        self.port_name = port
        self.baudrate = baudrate
        read = read_latency_timer_ms(port)
        self.latency_timer_ms = (latency_timer_ms if latency_timer_ms is not None else
                                 read if read is not None else FTDI_DEFAULT_LATENCY_MS)
        self.latency_timer_known = latency_timer_ms is not None or read is not None
        self.return_delay_s = return_delay_us * 1e-6
        self.lock = threading.RLock()
        self.errors = 0            # failed transfers, retried or not, for the status panel
        # The caller's deadline for a transfer and its retry (time.monotonic()), or None: a
        # retry that would end after it is not tried (the actuator sets it for a cycle).
        self.deadline_s: float | None = None
        self._sdk = import_sdk()
        self._port = None
        self._packets = None

    # ------------------------------------------------------------------ lifecycle

    def open(self) -> None:
        sdk = self._sdk
        import serial

        class _PortHandler(sdk.PortHandler):
            # The SDK opens serial.Serial(port_name); serial_for_url also takes pyserial URLs
            # (socket://, rfc2217://) and behaves the same on a device path. The SDK's port has
            # timeout=0 and its reader polls it in a loop: a busy spin that, in the real-time
            # control thread, starves every other thread on that core. A 1 ms read timeout
            # makes each poll wait in select() (GIL released) and return as soon as the bytes
            # asked for have arrived.
            def setupPort(self, cflag_baud):
                if self.is_open:
                    self.closePort()
                self.ser = serial.serial_for_url(self.port_name, baudrate=self.baudrate,
                                                 bytesize=serial.EIGHTBITS,
                                                 timeout=READ_POLL_S, write_timeout=1.0)
                self.is_open = True
                self.ser.reset_input_buffer()
                self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
                return True

        with self.lock:
            if self._port is not None:
                return
            port = _PortHandler(self.port_name)
            try:
                port.baudrate = self.baudrate
                if not port.setupPort(self.baudrate):
                    raise DeviceError(f"{self.port_name}: baud rate {self.baudrate} refused")
            except (OSError, ValueError) as exc:   # serial.SerialException is an OSError
                raise DeviceError(f"cannot open the servo bus {self.port_name}: {exc}") from exc
            self._port = port
            self._packets = sdk.PacketHandler(2.0)

    def close(self) -> None:
        with self.lock:
            if self._port is not None:
                try:
                    self._port.closePort()
                except OSError:
                    pass
                self._port = None

    # ------------------------------------------------------------------ transfers

    def _read_reply(self, port, ph, servo: int, size: int):
        """(data, result, error) of servo's status packet carrying `size` bytes: the SDK's
        readRx, which also takes a status of another length, as a reply that came after its
        request's timeout has; that one is refused here (COMM_RX_CORRUPT), never read as this
        request's data."""
        sdk = self._sdk
        while True:
            rx, result = ph.rxPacket(port, False)
            if result != sdk.COMM_SUCCESS or rx[_PKT_ID] == servo:
                break
        if result != sdk.COMM_SUCCESS:
            return [], result, 0
        length = rx[_PKT_LENGTH_L] | rx[_PKT_LENGTH_H] << 8     # unstuffed: error, data, CRC
        if length != size + 4:
            return [], sdk.COMM_RX_CORRUPT, 0
        return list(rx[_PKT_PARAMETER0 + 1:_PKT_PARAMETER0 + 1 + size]), result, rx[_PKT_ERROR]

    def _flush(self) -> None:
        """Drop what a reply that came after its timeout left in the input buffer: read
        with the next request's, it would pass for that request's answer."""
        try:
            self._port.ser.reset_input_buffer()
        except (AttributeError, OSError):
            pass

    def _drain(self, max_s: float = 0.0) -> None:
        """After a failed transfer, before its retry: wait until the line has been quiet for
        drain_quiet_s, dropping what comes, at most max_s (the failed transfer's reply time).
        A reply that came after its timeout is still arriving, and flushed too early it would
        pass for the retry's answer, or the next request's: the 1-byte replies of two reads
        (hardware error, watchdog) look alike."""
        ser = getattr(self._port, "ser", None)
        if ser is None:
            return
        quiet_s = self.drain_quiet_s
        start = last = time.monotonic()
        try:
            while time.monotonic() - start < max(max_s, quiet_s):
                waiting = ser.in_waiting
                if waiting:
                    ser.read(waiting)
                    last = time.monotonic()
                elif time.monotonic() - last >= quiet_s:
                    return
                time.sleep(0.001)
        except (AttributeError, OSError):
            pass

    def _require_open(self):
        if self._port is None:
            raise DeviceError(f"the servo bus {self.port_name} is not open")
        return self._port, self._packets

    def _comm_text(self, result: int) -> str:
        sdk = self._sdk
        return {sdk.COMM_RX_TIMEOUT: "no reply (timed out)",
                sdk.COMM_RX_CORRUPT: "the reply does not parse (corrupt or cut short)",
                sdk.COMM_TX_FAIL: "the packet could not be sent",
                sdk.COMM_PORT_BUSY: "the port is busy",
                sdk.COMM_TX_ERROR: "the packet is malformed"}.get(
            result, self._packets.getTxRxResult(result))

    def _check(self, servo: int, result: int, error: int, what: str,
               tolerate_alert: bool = False) -> None:
        sdk = self._sdk
        if result != sdk.COMM_SUCCESS:
            kind = NoReply if result in (sdk.COMM_RX_TIMEOUT, sdk.COMM_RX_CORRUPT) \
                else DeviceError
            raise kind(f"servo {servo}: {what}: {self._comm_text(result)}")
        if error & ALERT_BIT and not tolerate_alert:
            raise HardwareAlert(servo, f"servo {servo}: hardware error alert ({what})")
        if error & 0x7F:
            raise DeviceError(f"servo {servo}: {what}: "
                              f"{STATUS_ERRORS.get(error & 0x7F, f'error {error & 0x7F}')}")

    def _retry(self, servo: int, what: str, transfer, tolerate_alert: bool = False):
        """Run transfer() -> (value, result, error) with one retry on a communication failure."""
        with self.lock:
            last = None
            for attempt in range(2):
                self._flush()
                t0 = time.monotonic()
                value, result, error = transfer()
                if result == self._sdk.COMM_SUCCESS:
                    self._check(servo, result, error, what, tolerate_alert)
                    return value
                self.errors += 1
                last = (result, error)
                took = time.monotonic() - t0
                self._drain(took)
                if attempt == 0 and not self._time_to_retry(took):
                    break                       # no time left in the cycle: held and counted
            self._check(servo, *last, what)
            return None

    def ping(self, servo: int) -> int:
        """The servo's model number."""
        port, ph = self._require_open()
        return self._retry(servo, "ping", lambda: ph.ping(port, servo))

    def raw(self, transfer):
        """transfer(port, packet_handler) under the bus lock, input flushed: what this class does
        not wrap (a broadcast ping, a write awaiting no status: servo_provisioning)."""
        port, ph = self._require_open()
        with self.lock:
            self._flush()
            return transfer(port, ph)

    def reboot(self, servo: int, boot_timeout_s: float = REBOOT_WAIT_S) -> float:
        """The Reboot instruction (0x08), then ping until the servo answers again (its firmware
        restarts: RAM to its defaults, torque off, the hardware error cleared, the turn count
        lost). Returns the seconds it took to answer; DeviceError if it did not within
        boot_timeout_s. A servo in hardware error still takes the instruction: its status
        carries the alert, which is why it is rebooted."""
        port, ph = self._require_open()
        t0 = time.monotonic()
        self._retry(servo, "reboot", lambda: (None, *ph.reboot(port, servo)),
                    tolerate_alert=True)
        while True:
            time.sleep(0.02)
            try:
                with self.lock:
                    self._flush()
                    _, result, _ = ph.ping(port, servo)
                if result == self._sdk.COMM_SUCCESS:
                    return time.monotonic() - t0
            except OSError:
                pass
            if time.monotonic() - t0 > boot_timeout_s:
                raise DeviceError(f"servo {servo}: no answer {boot_timeout_s:g} s after its "
                                  "reboot: check its power and cable")

    def read(self, servo: int, field: tuple[int, int], signed: bool = False,
             tolerate_alert: bool = False) -> int:
        port, ph = self._require_open()
        address, size = field
        def transfer():
            result = ph.readTx(port, servo, address, size)
            if result != self._sdk.COMM_SUCCESS:
                return [], result, 0
            return self._read_reply(port, ph, servo, size)

        data = self._retry(servo, f"read of address {address}", transfer, tolerate_alert)
        if data is None or len(data) != size:
            raise DeviceError(f"servo {servo}: reply to the read of address {address} does not "
                              "parse")
        value = int.from_bytes(bytes(data), "little")
        return to_signed(value, size) if signed else value

    def write(self, servo: int, field: tuple[int, int], value: int,
              tolerate_alert: bool = False) -> None:
        port, ph = self._require_open()
        address, size = field

        def transfer():
            result, error = ph.writeTxRx(port, servo, address, size, to_bytes(value, size))
            return None, result, error

        self._retry(servo, f"write of address {address}", transfer, tolerate_alert)

    def sync_write(self, field: tuple[int, int], values: dict[int, int]) -> None:
        """One packet for every servo; sync write has no reply, so nothing to retry."""
        sdk = self._sdk
        port, ph = self._require_open()
        address, size = field
        with self.lock:
            group = sdk.GroupSyncWrite(port, ph, address, size)
            for servo, value in values.items():
                group.addParam(servo, to_bytes(value, size))
            result = group.txPacket()
            if result != sdk.COMM_SUCCESS:
                self.errors += 1
                raise DeviceError(f"servos {', '.join(map(str, values))}: sync write of address "
                                  f"{address}: {self._comm_text(result)}")

    def sync_read(self, field: tuple[int, int], servos: list[int], signed: bool = False,
                  tolerate_alert: bool = False) -> dict[int, int]:
        """One request, one status packet from each servo in turn. Unlike the SDK's
        GroupSyncRead, each servo's error byte is checked, so a hardware alert is caught on every
        read (tolerate_alert: read the data all the same, as a hold must)."""
        sdk = self._sdk
        port, ph = self._require_open()
        address, size = field
        with self.lock:
            for attempt in range(2):
                t0 = time.monotonic()
                try:
                    return self._sync_read_once(sdk, port, ph, address, size, servos, signed,
                                                tolerate_alert)
                except HardwareAlert:
                    raise
                except DeviceError:
                    self.errors += 1
                    took = time.monotonic() - t0
                    if attempt == 1:
                        raise
                    self._drain(took)
                    if not self._time_to_retry(took):
                        raise                   # no time left in the cycle: held and counted
            raise AssertionError("unreachable")

    def _sync_read_once(self, sdk, port, ph, address, size, servos, signed,
                        tolerate_alert) -> dict[int, int]:
        self._flush()
        result = ph.syncReadTx(port, address, size, list(servos), len(servos), False)
        if result != sdk.COMM_SUCCESS:
            raise DeviceError(f"servos {', '.join(map(str, servos))}: sync read of address "
                              f"{address}: {self._comm_text(result)}")
        request = 14 + len(servos)
        port.setPacketTimeoutMillis(1e3 * self.reply_timeout_s(request,
                                                               [11 + size] * len(servos)))
        values = {}
        for servo in servos:
            data, result, error = self._read_reply(port, ph, servo, size)
            self._check(servo, result, error, f"sync read of address {address}",
                        tolerate_alert)
            if len(data) != size:
                raise NoReply(f"servo {servo}: reply to the sync read of address {address} "
                              "does not parse")
            value = int.from_bytes(bytes(data), "little")
            values[servo] = to_signed(value, size) if signed else value
        return values
