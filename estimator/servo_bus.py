"""Live Dynamixel servos on a serial bus (``dynamixel-sdk``): :class:`ServoBus`.

One read per servo per sample: protocol 1.0 servos from Present Position
(address 36) through Present Voltage (42): position, speed, load, voltage;
protocol 2.0 servos from Present PWM (124) through Present Input Voltage
(144): PWM, current, velocity, position, voltage (the e-manuals' control
tables). A servo that does not answer, or answers with a bad checksum or a
hardware error, leaves its joint's registers NaN for that sample (and says
why in :attr:`BusSample.errors`): nothing is made up.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dynamics.servo import ServoSpec, servo_specs

from .exceptions import EstimatorError

#: (first address, byte count) of the block read per servo, per protocol.
BLOCKS = {1: (36, 7), 2: (124, 22)}


class BusError(EstimatorError, OSError):
    """The bus cannot be opened or configured (the port and reason named)."""


@dataclass(frozen=True)
class BusSample:
    """One read of every servo on the bus.

    Attributes:
        t: Host time at the read's start [s] (monotonic clock).
        ticks: Present Position per joint [ticks] (NaN: no answer).
        speed: Present Speed (1.0) or Present Velocity (2.0) [register units].
        torque: The torque reading per joint (the servo's
            :attr:`~dynamics.servo.ServoSpec.reading`): Present Load, Present
            Current or Present PWM [register counts].
        voltage: Supply [V] per joint.
        errors: Per joint ``""`` or why it has no values.
    """

    t: float
    ticks: np.ndarray
    speed: np.ndarray
    torque: np.ndarray
    voltage: np.ndarray
    errors: tuple[str, ...]

    @property
    def complete(self) -> bool:
        """Every servo answered."""
        return not any(self.errors)


def _word(data: Sequence[int], at: int, size: int, signed: bool) -> int:
    value = int.from_bytes(bytes(data[at : at + size]), "little", signed=signed)
    return value


class ServoBus:
    """The servos on one port (one protocol on the bus).

    Args:
        port: The serial device (``/dev/ttyUSB0``).
        servos: Each joint's servo (names or specs), one protocol for all.
        ids: Each joint's servo id (0–252).
        baud: The bus's baud rate.

    Raises:
        BusError: The port cannot be opened or set to ``baud``.
        ValueError: Servos of both protocols, or ids that do not fit.
    """

    def __init__(
        self,
        port: str,
        servos: Sequence[ServoSpec | str],
        ids: Sequence[int],
        baud: int = 1_000_000,
    ) -> None:
        from dynamixel_sdk import PacketHandler, PortHandler

        self.specs = servo_specs(servos)
        protocols = {s.protocol for s in self.specs}
        if len(protocols) != 1:
            raise ValueError(
                f"servos {[s.name for s in self.specs]} speak protocols "
                f"{sorted(protocols)}: one bus, one protocol"
            )
        if len(ids) != len(self.specs):
            raise ValueError(f"{len(ids)} ids for {len(self.specs)} servos")
        for i in ids:
            if not (isinstance(i, int) and 0 <= i <= 252):
                raise ValueError(f"servo id {i!r} must be an integer in 0–252")
        self.ids = list(ids)
        (self.protocol,) = protocols
        self.port_name = port
        self._port = PortHandler(port)
        try:
            opened = self._port.openPort()
        except Exception as exc:  # pyserial's SerialException and OSError
            raise BusError(f"{port}: cannot be opened ({exc})") from exc
        if not opened:
            raise BusError(f"{port}: cannot be opened")
        if not self._port.setBaudRate(baud):
            self._port.closePort()
            raise BusError(f"{port}: baud rate {baud} not accepted")
        self._packets = PacketHandler(float(self.protocol))

    def read(self) -> BusSample:
        """Read every servo once (module doc)."""
        from dynamixel_sdk import COMM_SUCCESS

        nq = len(self.specs)
        ticks, speed, torque, volts = (np.full(nq, np.nan) for _ in range(4))
        errors = []
        start, length = BLOCKS[self.protocol]
        t = time.monotonic()
        for j, (spec, servo_id) in enumerate(zip(self.specs, self.ids, strict=True)):
            data, result, error = self._packets.readTxRx(
                self._port, servo_id, start, length
            )
            if result != COMM_SUCCESS:
                errors.append(f"id {servo_id}: {self._packets.getTxRxResult(result)}")
                continue
            if error:
                errors.append(f"id {servo_id}: {self._packets.getRxPacketError(error)}")
                continue
            if self.protocol == 1:
                ticks[j] = _word(data, 0, 2, False)
                speed[j] = _word(data, 2, 2, False)
                torque[j] = _word(data, 4, 2, False)
                volts[j] = data[6] / 10
            else:
                pwm, current = _word(data, 0, 2, True), _word(data, 2, 2, True)
                torque[j] = current if spec.reading == "current" else pwm
                speed[j] = _word(data, 4, 4, True)
                ticks[j] = _word(data, 8, 4, True)
                volts[j] = _word(data, 20, 2, False) / 10
            errors.append("")
        return BusSample(t, ticks, speed, torque, volts, tuple(errors))

    def close(self) -> None:
        """Close the port."""
        self._port.closePort()

    def __enter__(self) -> ServoBus:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
