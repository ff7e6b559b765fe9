"""An RH56 on the wire: a ``pymodbus`` server with the hand's register map, driven by a
:class:`~gen2real.rollout.interfaces.HandBackend` (the sim twin's hand), so the real driver
(:class:`~gen2real.rollout.inspire.InspireHand`) can be run against it over Modbus TCP or RTU.

Every request runs the hand's firmware (pymodbus' ``SimDevice`` action): a write of ANGLE_SET /
FORCE_SET / SPEED_SET goes to the backend, and before a read ANGLE_ACT, FORCE_ACT, ERROR, STATUS
and TEMP are refreshed from it (ERROR or-ed with what :meth:`HandEmulator.inject_error` set). The sim twin's hand moves
toward ANGLE_SET at SPEED_SET's rate as the twin's physics advances, and its FORCE_ACT is the
simulated fingertip contact force.

The server runs on its own asyncio loop in a thread (:meth:`start_tcp`, :meth:`start_rtu`);
:func:`pty_pair` gives two linked serial ports for RTU without hardware.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import select
import threading
import tty

import numpy as np

from gen2real.rollout.inspire import REGISTERS, join_bytes
from gen2real.rollout.interfaces import HandBackend


class HandEmulator:
    def __init__(self, hand: HandBackend, device_id: int = 1):
        from pymodbus.simulator import DataType, SimData, SimDevice

        self.hand, self.device_id = hand, device_id
        self.base = REGISTERS["HAND_ID"]
        self.injected = np.zeros(6, dtype=int)
        self.requests = 0
        self._regs: list[int] | None = None
        values = [0] * 700
        values[0] = device_id
        for name in ("ANGLE_SET", "FORCE_SET", "SPEED_SET"):  # the hand powers up open, at full force and speed
            at = REGISTERS[name] - self.base
            values[at : at + 6] = [1000] * 6
        self.device = SimDevice(id=device_id, simdata=[SimData(address=self.base, values=values,
                                                               datatype=DataType.REGISTERS)],
                                action=self._action)  # fmt: skip
        self._thread: threading.Thread | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._server = None

    def inject_error(self, dof: int, code: int = 1) -> None:
        """Set an error byte of one degree of freedom (a test's stalled or overheated finger)."""
        self.injected[dof] = code

    async def _action(self, function_code, start_address, address, count, current_registers, set_values):
        """The hand's firmware at every request: a write of a SET block goes to the backend; before a
        read the state registers are refreshed from it."""
        self.requests += 1
        regs = current_registers

        def put(name, vals):
            at = REGISTERS[name] - start_address
            regs[at : at + len(vals)] = [int(v) & 0xFFFF for v in vals]

        if set_values is not None:
            for name, fn in (("ANGLE_SET", self.hand.set_angles), ("FORCE_SET", self.hand.set_forces),
                             ("SPEED_SET", self.hand.set_speeds)):  # fmt: skip
                at = REGISTERS[name]
                if address <= at < address + len(set_values):
                    new = list(set_values[at - address : at - address + 6])
                    old = regs[at - start_address : at - start_address + 6]
                    new = [o if v == 0xFFFF else v for v, o in zip(new, old, strict=False)]  # -1: unchanged
                    if len(new) == 6:
                        fn(np.array(new))
            return None
        s = self.hand.read()
        put("ANGLE_ACT", np.clip(s.angle, 0, 1000))
        put("FORCE_ACT", np.clip(s.force, -32768, 32767))
        put("ERROR", join_bytes(np.asarray(s.error) | self.injected))
        put("STATUS", join_bytes(s.status))
        put("TEMP", join_bytes(s.temperature))
        return None

    # -- serving --------------------------------------------------------------------------------
    def _run(self, make_server, started: threading.Event) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        asyncio.set_event_loop(loop)

        async def main():
            self._server = make_server()
            await self._server.serve_forever(background=True)  # listening once this returns
            started.set()
            await self._server.serving

        try:
            loop.run_until_complete(main())
        except asyncio.CancelledError:
            pass
        finally:
            loop.close()

    def _start(self, make_server, what: str) -> None:
        started = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(make_server, started), name="rh56-emulator",
                                        daemon=True)  # fmt: skip
        self._thread.start()
        if not started.wait(10.0):
            raise RuntimeError(f"the hand emulator did not start on {what}")

    def start_tcp(self, host: str = "127.0.0.1", port: int = 6000) -> None:
        from pymodbus.server import ModbusTcpServer

        self._start(lambda: ModbusTcpServer(self.device, address=(host, port)), f"{host}:{port}")

    def start_rtu(self, port: str, baud: int = 115200) -> None:
        from pymodbus import FramerType
        from pymodbus.server import ModbusSerialServer

        self._start(lambda: ModbusSerialServer(self.device, framer=FramerType.RTU, port=port, baudrate=baud,
                                               bytesize=8, parity="N", stopbits=1), port)  # fmt: skip

    def stop(self) -> None:
        if self._loop is not None and self._server is not None:
            fut = asyncio.run_coroutine_threadsafe(self._server.shutdown(), self._loop)
            with contextlib.suppress(Exception):  # a server already gone is stopped
                fut.result(timeout=5.0)
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self._thread = None


def pty_pair() -> tuple[str, str, callable]:
    """Two serial ports linked to each other (bytes written to one are read from the other), made of
    two pseudo-terminals and a thread copying between their masters: ``(port_a, port_b, close)``."""
    ma, sa = os.openpty()
    mb, sb = os.openpty()
    for fd in (sa, sb):
        tty.setraw(fd)
    running = threading.Event()
    running.set()

    def bridge():
        while running.is_set():
            r, _, _ = select.select([ma, mb], [], [], 0.05)
            for src in r:
                try:
                    data = os.read(src, 4096)
                except OSError:
                    return
                os.write(mb if src == ma else ma, data)

    t = threading.Thread(target=bridge, name="pty-bridge", daemon=True)
    t.start()

    def close():
        running.clear()
        t.join(timeout=2.0)
        for fd in (ma, mb, sa, sb):
            with contextlib.suppress(OSError):
                os.close(fd)

    return os.ttyname(sa), os.ttyname(sb), close
