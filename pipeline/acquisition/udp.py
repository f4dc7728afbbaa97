"""Robot encoders and trigger over UDP: the packet layout and the receiving device.

The robot controller sends one datagram per encoder sample (100 Hz) and one per edge of the
digital output it wires to the EMG system. All fields little-endian, no padding:

joint packet (``JOINT_FORMAT`` = ``<4sBBHId9d``, 92 bytes):
    magic    4 bytes  b"EXRB"
    version  uint8    1
    type     uint8    1 (joints)
    reserved uint16   0
    sequence uint32   sample counter, +1 per sample (wraps at 2**32)
    time_s   float64  robot clock time of the sample, s
    values   9 x float64: theta1..theta4 (rad), p1 (m), theta_p2..theta_p4 (rad), p7 (m)

trigger packet (``TRIGGER_FORMAT`` = ``<4sBBHIdB3x``, 24 bytes):
    magic, version as above; type uint8 2 (trigger); reserved uint16 0;
    sequence uint32   edge counter, +1 per edge
    time_s   float64  robot clock time of the edge, s
    level    uint8    level after the edge: 1 rising, 0 falling; then 3 pad bytes

The device cuts joint samples into 100 ms blocks by sequence number; a lost datagram becomes a
missing sample at its nominal time; late (out-of-order) datagrams are dropped.
"""

from __future__ import annotations

import select
import socket
import struct

import numpy as np

from pipeline.acquisition.cutter import BlockCutter
from pipeline.acquisition.device import (
    Block,
    Device,
    DeviceConnectionError,
    DeviceInfo,
    StreamInfo,
    monotonic,
)
from pipeline.recording.schema import JOINT_CHANNELS, JOINT_UNITS

MAGIC = b"EXRB"
VERSION = 1
TYPE_JOINTS, TYPE_TRIGGER = 1, 2
JOINT_FORMAT = "<4sBBHId9d"
TRIGGER_FORMAT = "<4sBBHIdB3x"
_JOINT = struct.Struct(JOINT_FORMAT)
_TRIGGER = struct.Struct(TRIGGER_FORMAT)
_HEAD = struct.Struct("<4sBB")


def pack_joints(sequence: int, time_s: float, values) -> bytes:
    """One joint datagram; values: 9 floats in JOINT_CHANNELS order (rad, m)."""
    v = [float(x) for x in values]
    if len(v) != len(JOINT_CHANNELS):
        raise ValueError(f"a joint packet carries {len(JOINT_CHANNELS)} values, got {len(v)}")
    return _JOINT.pack(MAGIC, VERSION, TYPE_JOINTS, 0, sequence & 0xFFFFFFFF, float(time_s), *v)


def pack_trigger(sequence: int, time_s: float, level: int) -> bytes:
    """One trigger-edge datagram (level 1 after a rising edge, 0 after a falling one)."""
    return _TRIGGER.pack(
        MAGIC, VERSION, TYPE_TRIGGER, 0, sequence & 0xFFFFFFFF, float(time_s), int(bool(level))
    )


def unpack(packet: bytes) -> tuple[int, int, float, tuple] | None:
    """(type, sequence, time_s, values) of a datagram, or None if it is not one of ours."""
    if len(packet) < _HEAD.size:
        return None
    magic, version, kind = _HEAD.unpack_from(packet)
    if magic != MAGIC or version != VERSION:
        return None
    if kind == TYPE_JOINTS and len(packet) == _JOINT.size:
        f = _JOINT.unpack(packet)
        return kind, f[4], f[5], f[6:]
    if kind == TYPE_TRIGGER and len(packet) == _TRIGGER.size:
        f = _TRIGGER.unpack(packet)
        return kind, f[4], f[5], (f[6],)
    return None


class RobotUdpDevice(Device):
    """Receives the robot's datagrams on ``host:port`` (0.0.0.0 = every interface).

    model, serial: how to describe the robot (the protocol's model; the serial as known).
    """

    name = "robot"

    def __init__(
        self,
        port: int,
        host: str = "0.0.0.0",
        *,
        rate_hz: float,
        model: str,
        serial: str = "",
        block_s: float = 0.1,
    ):
        super().__init__()
        self.host, self.port = host, int(port)
        self.rate_hz = float(rate_hz)
        self.model, self.serial = model, serial
        self.block_samples = max(1, round(block_s * self.rate_hz))
        self.ignored = 0  # datagrams that were not robot packets
        self._sock: socket.socket | None = None
        self._cutter: BlockCutter | None = None
        self._unwrap = _Unwrap()

    def _open(self) -> DeviceInfo:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            sock.bind((self.host, self.port))
        except OSError as exc:
            sock.close()
            raise DeviceConnectionError(
                self.name,
                f"cannot listen on UDP {self.host}:{self.port} ({exc.strerror or exc})",
                ("port number", "another program using the port", "network interface"),
            ) from None
        sock.setblocking(False)
        self._sock = sock
        self.port = sock.getsockname()[1]  # the real port when 0 was asked for
        return DeviceInfo(
            name=self.name,
            model=self.model,
            serial=self.serial,
            nominal_rate_hz=self.rate_hz,
            streams=(
                StreamInfo("/robot/joints", "joints", JOINT_CHANNELS, JOINT_UNITS, self.rate_hz),
                StreamInfo("/robot/trigger", "trigger", ("level",), ("1",), None),
            ),
            extra={"transport": f"udp:{self.host}:{self.port}", "packet": JOINT_FORMAT},
        )

    def _start(self) -> None:
        self._cutter = BlockCutter(
            "/robot/joints", len(JOINT_CHANNELS), self.rate_hz, self.block_samples
        )
        self._unwrap = _Unwrap()
        self._trigger_unwrap = _Unwrap()
        self._drain_socket()  # datagrams from before the start belong to no trial

    def read(self, timeout_s: float) -> list[Block]:
        sock = self._sock
        ready, _, _ = select.select([sock], [], [], timeout_s)
        if not ready:
            return []
        out: list[Block] = []
        host = monotonic()
        counters, times, values = [], [], []
        while True:
            try:
                packet = sock.recv(2048)
            except BlockingIOError:
                break
            msg = unpack(packet)
            if msg is None:
                self.ignored += 1
                continue
            kind, seq, t, vals = msg
            if kind == TYPE_JOINTS:
                counters.append(self._unwrap(seq))
                times.append(t)
                values.append(vals)
            else:
                out.append(
                    Block(
                        "/robot/trigger",
                        np.array([t]),
                        np.array([[float(vals[0])]]),
                        None,
                        host,
                        self._trigger_unwrap(seq) - self._trigger_unwrap.first,
                    )
                )
        if counters:
            out[:0] = self._cutter.add(counters, times, values, host)
        return out

    def drain(self) -> list[Block]:
        return self._cutter.flush(monotonic()) if self._cutter else []

    def _drain_socket(self) -> None:
        while True:
            try:
                self._sock.recv(2048)
            except BlockingIOError:
                return

    def _close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None


class _Unwrap:
    """Turn a 32-bit wrapping counter into a monotonically growing integer."""

    def __init__(self):
        self.first: int | None = None
        self._last: int | None = None

    def __call__(self, value: int) -> int:
        if self._last is None:
            self._last = self.first = int(value)
            return self._last
        step = (int(value) - self._last) & 0xFFFFFFFF
        if step >= 1 << 31:
            step -= 1 << 32  # went backwards: a late packet
        self._last += step
        return self._last
