"""The Inspire RH56 hand over Modbus (``pymodbus``): TCP (the DFTP's 192.168.11.210:6000) or RTU
on RS485 (115200 8N1). A :class:`~gen2real.rollout.interfaces.HandBackend`.

Registers (decimal holding registers, ASSETS.md): six 16-bit values each, in the hand's order
(little, ring, middle, index, thumb bend, thumb rotation), 0-1000: ANGLE_SET 1486, FORCE_SET 1498,
SPEED_SET 1522, ANGLE_ACT 1546, FORCE_ACT 1582; ERROR 1606, STATUS 1612 and TEMP 1618 hold one
byte per degree of freedom, three registers each, the low byte first.
"""

from __future__ import annotations

import numpy as np

from gen2real.errors import Gen2RealError, MissingResourceError
from gen2real.rollout.interfaces import HandState

REGISTERS = {"HAND_ID": 1000, "CLEAR_ERROR": 1004, "SAVE": 1005, "POS_SET": 1474, "ANGLE_SET": 1486,
             "FORCE_SET": 1498, "SPEED_SET": 1522, "POS_ACT": 1534, "ANGLE_ACT": 1546, "FORCE_ACT": 1582,
             "CURRENT": 1594, "ERROR": 1606, "STATUS": 1612, "TEMP": 1618}  # fmt: skip
#: the registers holding one byte per dof (three registers, low byte first)
BYTE_REGISTERS = ("ERROR", "STATUS", "TEMP")


class HandError(Gen2RealError):
    """The hand refused or did not answer a Modbus request."""


def split_bytes(words: list[int]) -> np.ndarray:
    """Six per-dof bytes of three registers (low byte first)."""
    out = []
    for w in words:
        out += [int(w) & 0xFF, (int(w) >> 8) & 0xFF]
    return np.array(out, dtype=int)


def join_bytes(values) -> list[int]:
    """Three registers of six per-dof bytes (low byte first)."""
    v = [int(x) & 0xFF for x in values]
    return [v[0] | v[1] << 8, v[2] | v[3] << 8, v[4] | v[5] << 8]


def signed(words: list[int]) -> np.ndarray:
    """16-bit registers as signed values (FORCE_ACT reads negative when a finger is pushed open)."""
    a = np.asarray(words, dtype=np.int64)
    return np.where(a >= 0x8000, a - 0x10000, a)


class InspireHand:
    """The RH56 at a Modbus address.

    Args:
        transport: ``tcp`` or ``rtu``.
        host, port: Modbus TCP (tcp).
        serial, baud: the RS485 adapter (rtu).
        device_id: the hand's unit id (HAND_ID, default 1).
    """

    name = "Inspire RH56 (Modbus)"

    def __init__(self, transport: str = "tcp", host: str = "192.168.11.210", port: int = 6000,
                 serial: str = "/dev/ttyUSB0", baud: int = 115200, device_id: int = 1,
                 timeout: float = 0.5):  # fmt: skip
        from pymodbus.client import ModbusSerialClient, ModbusTcpClient

        self.device_id = device_id
        if transport == "tcp":
            self.address = f"modbus-tcp://{host}:{port} (unit {device_id})"
            self.client = ModbusTcpClient(host, port=port, timeout=timeout, retries=1)
        elif transport == "rtu":
            self.address = f"modbus-rtu://{serial}@{baud} (unit {device_id})"
            self.client = ModbusSerialClient(serial, baudrate=baud, bytesize=8, parity="N", stopbits=1,
                                             timeout=timeout, retries=1)  # fmt: skip
        else:
            raise ValueError(f"unknown hand transport {transport!r}: tcp or rtu")
        if not self.client.connect():
            raise MissingResourceError(
                f"no Inspire hand answers at {self.address}: check rollout.hardware.hand_* (the DFTP's default is "
                "192.168.11.210:6000), the cable and the hand's power"
            )
        self.commands = 0

    # -- registers ------------------------------------------------------------------------------
    def write(self, name: str, values) -> None:
        vals = [int(v) & 0xFFFF for v in values]
        rr = self.client.write_registers(REGISTERS[name], vals, device_id=self.device_id)
        if rr.isError():
            raise HandError(f"the hand at {self.address} refused writing {name} ({REGISTERS[name]}): {rr}")

    def read_registers(self, name: str, count: int = 6) -> list[int]:
        rr = self.client.read_holding_registers(REGISTERS[name], count=count, device_id=self.device_id)
        if rr.isError():
            raise HandError(f"the hand at {self.address} refused reading {name} ({REGISTERS[name]}): {rr}")
        return list(rr.registers)

    # -- HandBackend ----------------------------------------------------------------------------
    def _six(self, name: str, values) -> None:
        v = np.asarray(values)
        if v.shape != (6,) or np.any(v < -1) or np.any(v > 1000):
            raise ValueError(f"{name} needs 6 values in 0-1000 (-1: leave unchanged), got {values!r}")
        self.write(name, v)

    def set_angles(self, angles) -> None:
        self._six("ANGLE_SET", angles)
        self.commands += 1

    def set_forces(self, forces) -> None:
        self._six("FORCE_SET", forces)

    def set_speeds(self, speeds) -> None:
        self._six("SPEED_SET", speeds)

    def clear_errors(self) -> None:
        self.write("CLEAR_ERROR", [1])

    def read(self) -> HandState:
        return HandState(angle=np.array(self.read_registers("ANGLE_ACT")),
                         force=signed(self.read_registers("FORCE_ACT")),
                         error=split_bytes(self.read_registers("ERROR", 3)),
                         status=split_bytes(self.read_registers("STATUS", 3)),
                         temperature=split_bytes(self.read_registers("TEMP", 3)))  # fmt: skip

    def close(self) -> None:
        self.client.close()
