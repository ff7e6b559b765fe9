"""A small RTDE peer: the controller's side of Universal Robots' Real-Time Data Exchange on
port 30004, enough for ``ur_rtde``'s ``RTDEReceiveInterface`` (tests, and a hardware-free loop
against the sim twin).

The protocol (UR's RTDE guide): each package is ``uint16 size, uint8 type, payload``, big-endian.
The client asks the protocol version (``V``, answered accepted), the controller version (``v``),
sets up an output recipe (``O``: frequency and comma-separated variable names, answered with the
recipe id and each variable's type), and starts (``S``); the peer then streams data packages
(``U``: the recipe id and each variable's value) at the recipe's frequency until paused (``P``) or
disconnected. Values come from a :class:`PeerState`, shared memory another process (the twin, a
test) writes.
"""

from __future__ import annotations

import multiprocessing as mp
import socket
import struct
import time

#: RTDE output variables the peer serves, and their RTDE types
TYPES = {
    "timestamp": "DOUBLE", "actual_q": "VECTOR6D", "actual_qd": "VECTOR6D", "target_q": "VECTOR6D",
    "target_qd": "VECTOR6D", "actual_TCP_pose": "VECTOR6D", "actual_TCP_speed": "VECTOR6D",
    "target_TCP_pose": "VECTOR6D", "actual_TCP_force": "VECTOR6D", "robot_mode": "INT32", "safety_mode": "INT32",
    "safety_status": "INT32", "runtime_state": "UINT32", "robot_status_bits": "UINT32",
    "safety_status_bits": "UINT32", "speed_scaling": "DOUBLE", "target_speed_fraction": "DOUBLE",
    "actual_digital_input_bits": "UINT64", "actual_digital_output_bits": "UINT64",
}  # fmt: skip
FORMATS = {"DOUBLE": ">d", "VECTOR6D": ">6d", "VECTOR3D": ">3d", "INT32": ">i", "UINT32": ">I", "UINT64": ">Q",
           "VECTOR6INT32": ">6i", "VECTOR6UINT32": ">6I", "UINT8": ">B", "BOOL": ">?"}  # fmt: skip
#: safety_status_bits (UR's RTDE guide): the bit of each flag
SAFETY_BITS = {"normal": 0, "reduced": 1, "protective_stopped": 2, "recovery": 3, "safeguard_stopped": 4,
               "system_emergency_stopped": 5, "robot_emergency_stopped": 6, "emergency_stopped": 7,
               "violation": 8, "fault": 9, "stopped_due_to_safety": 10}  # fmt: skip
#: the slots of the shared state (name → its width in doubles)
SLOTS = {"timestamp": 1, "actual_q": 6, "actual_qd": 6, "target_q": 6, "target_qd": 6, "actual_TCP_pose": 6,
         "actual_TCP_speed": 6, "target_TCP_pose": 6, "actual_TCP_force": 6, "robot_mode": 1, "safety_mode": 1,
         "safety_status": 1, "runtime_state": 1, "robot_status_bits": 1, "safety_status_bits": 1,
         "speed_scaling": 1, "target_speed_fraction": 1, "actual_digital_input_bits": 1,
         "actual_digital_output_bits": 1}  # fmt: skip


class PeerState:
    """The peer's values in shared memory (``mp.Array``), readable and writable by name."""

    def __init__(self, array=None):
        self.array = array if array is not None else mp.get_context("spawn").Array("d", sum(SLOTS.values()))
        self._at, at = {}, 0
        for name, n in SLOTS.items():
            self._at[name] = (at, n)
            at += n
        if array is None:
            self.set(robot_mode=7, safety_mode=1, safety_status_bits=1 << SAFETY_BITS["normal"], runtime_state=2,
                     robot_status_bits=0b11, speed_scaling=1.0, target_speed_fraction=1.0)  # fmt: skip

    def set(self, **values) -> None:
        with self.array.get_lock():
            for name, v in values.items():
                at, n = self._at[name]
                self.array[at : at + n] = [float(x) for x in (v if n > 1 else [v])]

    def get(self, name: str):
        at, n = self._at[name]
        vals = self.array[at : at + n]
        return list(vals) if n > 1 else vals[0]


def _pack_value(kind: str, v) -> bytes:
    fmt = FORMATS[kind]
    if kind in ("VECTOR6D", "VECTOR3D"):
        return struct.pack(fmt, *v)
    if kind in ("VECTOR6INT32", "VECTOR6UINT32"):
        return struct.pack(fmt, *(int(x) for x in v))
    if kind == "DOUBLE":
        return struct.pack(fmt, float(v))
    return struct.pack(fmt, int(v))


def _send(conn: socket.socket, kind: str, payload: bytes = b"") -> None:
    conn.sendall(struct.pack(">HB", 3 + len(payload), ord(kind)) + payload)


def _recv_exact(conn: socket.socket, n: int) -> bytes:
    out = b""
    while len(out) < n:
        chunk = conn.recv(n - len(out))
        if not chunk:
            raise ConnectionError("the RTDE client closed the connection")
        out += chunk
    return out


def serve(state: PeerState, host: str = "127.0.0.1", port: int = 30004, ready=None,
          controller_version: tuple[int, int, int, int] = (5, 15, 0, 0)) -> None:  # fmt: skip
    """Serve RTDE clients one after another on ``host:port`` forever (``ready.set()`` once listening)."""
    srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind((host, port))
    srv.listen(4)
    if ready is not None:
        ready.set()
    while True:
        conn, _ = srv.accept()
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        try:
            _session(conn, state, controller_version)
        except (ConnectionError, OSError):
            pass
        finally:
            conn.close()


def _session(conn: socket.socket, state: PeerState, version) -> None:
    recipe: list[tuple[str, str]] = []
    period, streaming, t_next = 0.002, False, 0.0
    conn.settimeout(0.0005)
    while True:
        try:
            head = conn.recv(3, socket.MSG_PEEK)
            if not head:
                return
            if len(head) < 3:
                raise TimeoutError
            conn.settimeout(None)
            size, kind = struct.unpack(">HB", _recv_exact(conn, 3))
            body = _recv_exact(conn, size - 3)
            conn.settimeout(0.0005)
        except (TimeoutError, BlockingIOError):
            if streaming and time.perf_counter() >= t_next:
                payload = struct.pack(">B", 1) + b"".join(_pack_value(k, state.get(n)) for n, k in recipe)
                _send(conn, "U", payload)
                t_next += period
            continue
        c = chr(kind)
        if c == "V":
            _send(conn, "V", struct.pack(">B", 1 if struct.unpack(">H", body[:2])[0] in (1, 2) else 0))
        elif c == "v":
            _send(conn, "v", struct.pack(">IIII", *version))
        elif c == "O":
            freq = struct.unpack(">d", body[:8])[0]
            names = [n for n in body[8:].decode().split(",") if n]
            recipe = [(n, TYPES.get(n, "NOT_FOUND")) for n in names]
            period = 1.0 / freq if freq > 0 else 0.002
            _send(conn, "O", struct.pack(">B", 1) + ",".join(k for _, k in recipe).encode())
            recipe = [(n, k) for n, k in recipe if k != "NOT_FOUND"]
        elif c == "S":
            streaming, t_next = True, time.perf_counter()
            _send(conn, "S", struct.pack(">B", 1))
        elif c == "P":
            streaming = False
            _send(conn, "P", struct.pack(">B", 1))
        elif c == "I":  # input recipes: accepted, nothing is driven by them
            _send(conn, "I", struct.pack(">B", 2) + b"")


def _serve_process(array, host, port, ready):
    serve(PeerState(array), host, port, ready)


def start_peer(host: str = "127.0.0.1", port: int = 30004, timeout: float = 10.0) -> tuple[mp.Process, PeerState]:
    """The peer in its own process (``ur_rtde`` holds the GIL while it connects, so the peer cannot
    be a thread of the client's process): ``(process, state)``; terminate the process to stop it."""
    ctx = mp.get_context("spawn")
    state = PeerState()
    ready = ctx.Event()
    proc = ctx.Process(target=_serve_process, args=(state.array, host, port, ready), daemon=True)
    proc.start()
    if not ready.wait(timeout):
        proc.terminate()
        raise RuntimeError(f"the RTDE peer did not start listening on {host}:{port}")
    return proc, state
