"""An emulated Dynamixel bus on a pseudo-terminal, for the live tests.

A thread answers the instruction packets that arrive on the pty's master
end as servos would, from their control tables: protocol 1.0 (FF FF, the
one-byte checksum) and 2.0 (FF FF FD 00, CRC-16 and byte stuffing), READ
and PING. Written from the ROBOTIS e-manual's packet descriptions, not from
the SDK: the SDK under test talks to it through the pty's device path as it
would to a USB adapter. Faults: a corrupted checksum every so many
answers, and a servo that stops answering after so many.
"""

from __future__ import annotations

import os
import select
import threading
import tty

PING, READ = 0x01, 0x02


def crc16(data: bytes) -> int:
    """CRC-16 of protocol 2.0: polynomial 0x8005, initial 0, no reflection."""
    crc = 0
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else crc << 1
            crc &= 0xFFFF
    return crc


def _stuff(params: bytes) -> bytes:
    """Protocol 2.0 byte stuffing: FF FF FD becomes FF FF FD FD."""
    out, run = bytearray(), 0
    for byte in params:
        out.append(byte)
        if run == 2 and byte == 0xFD:
            out.append(0xFD)
            run = 0
        elif byte == 0xFF:
            run = min(run + 1, 2)
        else:
            run = 0
    return bytes(out)


class ServoEmulator:
    """Servos on a pty: ``tables`` maps id → bytearray control table.

    Args:
        protocol: 1 or 2.
        tables: Servo id → its control table (bytes from address 0).
        corrupt_every: Corrupt the checksum of every n-th answer (0: never).
        silent_after: Servo id → how many answers it gives, then none.
    """

    def __init__(self, protocol, tables, corrupt_every=0, silent_after=None):
        self.protocol, self.tables = protocol, tables
        self.corrupt_every = corrupt_every
        self.silent_after = dict(silent_after or {})
        self.answers = 0
        self._answered = dict.fromkeys(tables, 0)
        self.master, slave = os.openpty()
        tty.setraw(self.master)
        self.device = os.ttyname(slave)
        self._slave = slave
        self._buffer = bytearray()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        os.close(self.master)
        os.close(self._slave)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _serve(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self.master], [], [], 0.05)
            if not ready:
                continue
            try:
                self._buffer += os.read(self.master, 1024)
            except OSError:
                return
            while True:
                packet = self._take()
                if packet is None:
                    break
                self._answer(*packet)

    def _take(self):
        """The next whole instruction packet (id, instruction, params), or None."""
        buf = self._buffer
        head = b"\xff\xff" if self.protocol == 1 else b"\xff\xff\xfd\x00"
        at = buf.find(head)
        if at < 0:
            return None
        del buf[:at]
        if self.protocol == 1:
            if len(buf) < 4 or len(buf) < 4 + buf[3]:
                return None
            servo, length = buf[2], buf[3]
            body = bytes(buf[2 : 4 + length])
            del buf[: 4 + length]
            if (~sum(body[:-1])) & 0xFF != body[-1]:
                return None  # a bad instruction: a servo ignores it
            return servo, body[2], body[3:-1]
        if len(buf) < 7:
            return None
        servo, length = buf[4], buf[5] | buf[6] << 8
        if len(buf) < 7 + length:
            return None
        packet = bytes(buf[: 7 + length])
        del buf[: 7 + length]
        if crc16(packet[:-2]) != (packet[-2] | packet[-1] << 8):
            return None
        return servo, packet[7], packet[8:-2]

    def _answer(self, servo, instruction, params) -> None:
        table = self.tables.get(servo)
        if table is None:
            return  # nobody there: the host times out
        if self._answered[servo] >= self.silent_after.get(servo, 1 << 60):
            return
        if instruction == READ:
            if self.protocol == 1:
                address, count = params[0], params[1]
            else:
                address, count = params[0] | params[1] << 8, params[2] | params[3] << 8
            data = bytes(table[address : address + count])
        elif instruction == PING:
            data = b"" if self.protocol == 1 else bytes(table[0:3])
        else:
            return
        self._answered[servo] += 1
        self.answers += 1
        os.write(self.master, self._status(servo, data))

    def _status(self, servo: int, data: bytes) -> bytes:
        corrupt = self.corrupt_every and self.answers % self.corrupt_every == 0
        if self.protocol == 1:
            body = bytes([servo, len(data) + 2, 0]) + data
            check = (~sum(body)) & 0xFF
            return b"\xff\xff" + body + bytes([check ^ (0xFF if corrupt else 0)])
        params = _stuff(bytes([0]) + data)  # the error byte, then the data
        length = len(params) + 3  # instruction + CRC
        packet = b"\xff\xff\xfd\x00" + bytes([servo, length & 0xFF, length >> 8, 0x55])
        packet += params
        crc = crc16(packet) ^ (0xFFFF if corrupt else 0)
        return packet + bytes([crc & 0xFF, crc >> 8])


def protocol1_table(ticks: int, speed: int, load: int, volts: float) -> bytearray:
    """An MX/AX control table with its Present Position..Voltage (36–42)."""
    table = bytearray(74)
    table[36:38] = ticks.to_bytes(2, "little")
    table[38:40] = speed.to_bytes(2, "little")
    table[40:42] = load.to_bytes(2, "little")
    table[42] = round(volts * 10)
    return table


def protocol2_table(ticks, velocity, current, pwm, volts) -> bytearray:
    """An X-series control table with Present PWM..Input Voltage (124–145)."""
    table = bytearray(147)
    table[124:126] = pwm.to_bytes(2, "little", signed=True)
    table[126:128] = current.to_bytes(2, "little", signed=True)
    table[128:132] = velocity.to_bytes(4, "little", signed=True)
    table[132:136] = ticks.to_bytes(4, "little", signed=True)
    table[144:146] = round(volts * 10).to_bytes(2, "little")
    return table
