"""Protocol 2.0 framing, written from the protocol (the ROBOTIS e-Manual), not from the SDK: header
FF FF FD 00, id, length, instruction, parameters, CRC-16 (polynomial 0x8005, no reflection,
initial 0), byte stuffing FF FF FD -> FF FF FD FD in the body."""

from __future__ import annotations

from drivers.dynamixel.emulator.servo import HEADER


def crc16(data: bytes) -> int:
    """CRC-16/BUYPASS (poly 0x8005), computed bit by bit (the SDK uses a table)."""
    crc = 0
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else crc << 1
            crc &= 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    out = bytearray()
    for b in body:
        out.append(b)
        if len(out) >= 3 and out[-3:] == b"\xff\xff\xfd":
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    out = bytearray()
    i = 0
    while i < len(body):
        out.append(body[i])
        if len(out) >= 3 and out[-3:] == b"\xff\xff\xfd" and i + 1 < len(body) \
                and body[i + 1] == 0xFD:
            i += 1
        i += 1
    return bytes(out)


def packet(servo: int, instruction: int, params: bytes) -> bytes:
    body = stuff(bytes([instruction]) + params)
    head = HEADER + bytes([servo]) + (len(body) + 2).to_bytes(2, "little")
    raw = head + body
    return raw + crc16(raw).to_bytes(2, "little")
