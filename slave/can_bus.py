"""CAN I/O over python-can (the only module that imports ``can``), with bus-load accounting.

Buses come from python-can's config: ``socketcan`` on the machine (``can0``, 500 kbit/s),
``udp_multicast`` between processes on one host (the simulation default here: this kernel has no
vcan), ``virtual`` inside one process. For ``udp_multicast`` teleforce uses python-can's default
IPv4 group and port (239.74.163.2:43113) and, unless ``loopback_only`` is off, pins the sockets
to the loopback interface, so simulated CAN traffic never leaves the host (python-can's IPv6
default group cannot be routed over loopback).

On that loopback bus a node may send the frames of one cycle together (``CanPort.send_all``): one
datagram carrying python-can's own message map of each frame, as a msgpack array in send order;
a single frame is the map alone, python-can's format unchanged. Each datagram costs a system
call on both sides, and the simulated machine sends four frames a cycle. Any python-can program
reads both through the ``udp_multicast_lo`` interface (``LoopbackUdpMulticastBus``).
"""

from __future__ import annotations

import ctypes
import select
import socket
import struct
import sys
import time
from collections import deque
from dataclasses import dataclass
from typing import Iterable

import can
import msgpack
from can.interfaces.udp_multicast import UdpMulticastBus
from can.interfaces.udp_multicast.bus import SO_TIMESTAMPNS, GeneralPurposeUdpMulticastBus
from can.interfaces.udp_multicast.utils import pack_message

from common.config import require
from slave.can_codec import frame_bits


@dataclass(frozen=True, slots=True)
class CanConfig:
    interface: str = "udp_multicast"
    channel: str = UdpMulticastBus.DEFAULT_GROUP_IPv4
    port: int = 43113  # udp_multicast only
    bitrate: int = 500_000
    loopback_only: bool = True  # udp_multicast only

    def __post_init__(self) -> None:
        require(self.interface in ("socketcan", "udp_multicast", "virtual"),
                f"CAN interface must be socketcan, udp_multicast or virtual, got {self.interface!r}")
        require(bool(self.channel), "CAN channel must not be empty")
        require(0 < self.port < 65536, "CAN port must be in 1..65535")
        require(self.bitrate > 0, "bitrate must be > 0")


class CanPort:
    """One node's connection to the bus: send and receive (id, data) frames, count the load."""

    def __init__(self, cfg: CanConfig, load_window_s: float = 1.0) -> None:
        self.cfg = cfg
        if cfg.interface == "udp_multicast":
            if cfg.loopback_only:
                self._bus = LoopbackUdpMulticastBus(channel=cfg.channel, port=cfg.port)
            else:
                self._bus = can.Bus(interface="udp_multicast", channel=cfg.channel, port=cfg.port)
        elif cfg.interface == "virtual":
            self._bus = can.Bus(interface="virtual", channel=cfg.channel)
        else:
            self._bus = can.Bus(interface="socketcan", channel=cfg.channel, bitrate=cfg.bitrate)
        self._window_s = load_window_s
        self._bits: deque[tuple[float, int]] = deque()
        self.sent = self.received = self.send_errors = self.error_frames = 0
        self._batched = isinstance(self._bus, LoopbackUdpMulticastBus)

    def send(self, frame_id: int, data: bytes, extended: bool = False) -> bool:
        try:
            self._bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=extended), timeout=0.005)
        except can.CanError:
            self.send_errors += 1
            return False
        self.sent += 1
        self._account(len(data), extended)
        return True

    def send_all(self, frames: Iterable[tuple[int, bytes, bool]]) -> int:
        """The frames of one cycle, in order (id, data, extended); how many went. On the simulated
        loopback bus they go in one datagram; on others one by one, as ``send``."""
        frames = list(frames)
        if not self._batched or len(frames) < 2:
            return sum(self.send(*frame) for frame in frames)
        try:
            self._bus.send_all([can.Message(arbitration_id=i, data=d, is_extended_id=x) for i, d, x in frames])
        except can.CanError:
            self.send_errors += len(frames)
            return 0
        self.sent += len(frames)
        for _, data, extended in frames:
            self._account(len(data), extended)
        return len(frames)

    def recv(self, timeout_s: float = 0.0) -> tuple[int, bytes, float] | None:
        """(frame id, data, receive stamp in s) or None. The stamp is the kernel's where the
        interface gives one (socketcan, udp_multicast): wall-clock based, for differences only."""
        msg = self._bus.recv(timeout=timeout_s)
        return None if msg is None else self._frame(msg)

    def drain(self) -> list[tuple[int, bytes, float]]:
        """Every frame waiting now, oldest first, without blocking."""
        if self._batched:  # every datagram waiting, each read once
            return [frame for msg in self._bus.drain() if (frame := self._frame(msg)) is not None]
        frames = []
        while (msg := self._bus.recv(timeout=0.0)) is not None:
            if (frame := self._frame(msg)) is not None:
                frames.append(frame)
        return frames

    def _frame(self, msg: can.Message) -> tuple[int, bytes, float] | None:
        if msg.is_error_frame:
            self.error_frames += 1  # the controller's report of a bus error (socketcan)
            return None
        if msg.is_remote_frame:
            return None
        self.received += 1
        self._account(msg.dlc, msg.is_extended_id)
        return msg.arbitration_id, bytes(msg.data), msg.timestamp

    @property
    def undecodable(self) -> int:
        """Datagrams on the simulated bus that carried no python-can frame (counted, dropped)."""
        return getattr(self._bus, "undecodable", 0)

    def _account(self, dlc: int, extended: bool) -> None:
        now = time.monotonic()
        self._bits.append((now, frame_bits(dlc, extended)))
        while self._bits and self._bits[0][0] < now - self._window_s:
            self._bits.popleft()

    def bus_load(self) -> float:
        """Share of the bitrate used by the frames this node sent and saw, over the last window."""
        now = time.monotonic()
        bits = sum(b for t, b in self._bits if t >= now - self._window_s)
        return bits / (self.cfg.bitrate * self._window_s)

    def close(self) -> None:
        self._bus.shutdown()

    def __enter__(self) -> "CanPort":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _LoopbackGroup(GeneralPurposeUdpMulticastBus):
    """python-can's multicast socket, but bound to the loopback interface from the start.

    Joining the group on loopback (not on "any" interface) keeps even the kernel's IGMP
    membership reports off the host's network interfaces. Frames go out through a second socket
    of their own port, so this node can tell its own frames from the others' without unpacking
    them and, as on socketcan, does not receive them (multicast on one host loops every datagram
    back to every member, the sender included). A socket filter drops them in the kernel, so a
    cycle's drain makes no read for them (``drop_own_datagrams``); the check in ``recv`` stays for
    a kernel that refuses the filter.
    """

    def _create_socket(self, address_family: socket.AddressFamily) -> socket.socket:
        if address_family != socket.AF_INET:
            raise OSError("udp_multicast on loopback needs an IPv4 group")
        lo = socket.inet_aton("127.0.0.1")
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            for s in (sock, tx):
                s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, struct.pack("@I", self.hop_limit))
                s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, lo)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            if hasattr(socket, "SO_REUSEPORT"):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
            # Kernel receive stamps, as socketcan gives: velocity estimates need the sample times.
            sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
            self.timestamp_nanosecond = True
            tx.bind(("127.0.0.1", 0))
            tx.setblocking(False)
            self.own_filtered = drop_own_datagrams(sock, tx.getsockname()[1])  # before the first can come
            sock.bind(("", self.port))
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, socket.inet_aton(self.group) + lo)
            sock.setblocking(False)  # receiving polls (recv below); waiting goes through select
        except OSError:
            sock.close()
            tx.close()
            raise
        self._tx, self._own = tx, tx.getsockname()
        return sock

    def send(self, data: bytes, timeout: float | None = None) -> None:
        """Never waits: a datagram the socket cannot take at once is an error (counted by the
        port), as a full transmit queue is on socketcan."""
        try:
            self._tx.sendto(data, self._send_destination)
        except OSError as exc:
            raise can.CanOperationError(f"failed to send to the multicast group: {exc}") from exc

    def recv(self, timeout: float | None = None):
        """The next frame from another node, or None once ``timeout`` has passed (0: a poll, one
        non-blocking read per datagram waiting; the loops drain the bus every cycle)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            try:
                data, ancillary, _, sender = self._socket.recvmsg(self.max_buffer, self.received_ancillary_buffer_size)
            except BlockingIOError:
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0.0:
                    return None
                select.select([self._socket], [], [], left)
                continue
            except OSError as exc:
                raise can.CanOperationError(f"failed to receive from the multicast socket: {exc}") from exc
            if sender == self._own:
                continue  # our own frame
            if len(ancillary) != 1 or ancillary[0][:2] != (socket.SOL_SOCKET, SO_TIMESTAMPNS):
                raise can.CanOperationError("expected exactly the kernel receive stamp with each datagram")
            seconds, nanoseconds = struct.unpack(self.received_timestamp_struct, ancillary[0][2])
            return data, sender, seconds + nanoseconds * 1e-9

    def shutdown(self) -> None:
        super().shutdown()
        self._tx.close()


SO_ATTACH_FILTER = 26  # linux/asm-generic/socket.h
_LOOPBACK = 0x7F000001


def drop_own_datagrams(sock: socket.socket, own_port: int) -> bool:
    """Attach a classic BPF filter to ``sock`` that drops datagrams from 127.0.0.1:``own_port``
    (this node's sending socket); whether the kernel took it. On a UDP socket the filter sees the
    datagram from its UDP header (source port at offset 0) and the IP header at SKF_NET_OFF."""
    if not sys.platform.startswith("linux"):
        return False
    skf_net_off = -0x100000
    program = [
        (0x28, 0, 0, 0),                                     # ldh [0]: UDP source port
        (0x15, 0, 3, own_port),                              # jeq own_port, else accept
        (0x20, 0, 0, (skf_net_off + 12) & 0xFFFFFFFF),       # ld [net + 12]: IPv4 source address
        (0x15, 0, 1, _LOOPBACK),                             # jeq 127.0.0.1, else accept
        (0x06, 0, 0, 0),                                     # ret 0: drop
        (0x06, 0, 0, 0xFFFFFFFF),                            # ret all: accept
    ]
    code = ctypes.create_string_buffer(b"".join(struct.pack("HBBI", *op) for op in program))
    fprog = struct.pack("HP", len(program), ctypes.addressof(code))  # struct sock_fprog
    try:
        sock.setsockopt(socket.SOL_SOCKET, SO_ATTACH_FILTER, fprog)
    except OSError:
        return False
    return True


def _as_map(m: can.Message) -> dict:
    """python-can's message map (``udp_multicast.utils.pack_message``'s; a test checks they agree)."""
    return {"timestamp": m.timestamp, "arbitration_id": m.arbitration_id, "is_extended_id": m.is_extended_id,
            "is_remote_frame": m.is_remote_frame, "is_error_frame": m.is_error_frame, "channel": m.channel,
            "dlc": m.dlc, "data": m.data, "is_fd": m.is_fd, "bitrate_switch": m.bitrate_switch,
            "error_state_indicator": m.error_state_indicator}


def pack_frames(messages: list[can.Message]) -> bytes:
    """One datagram for the frames: python-can's own for one, an array of its maps for several."""
    if len(messages) == 1:
        return pack_message(messages[0])
    return msgpack.packb([_as_map(m) for m in messages], use_bin_type=True)


def unpack_frames(data: bytes, stamp_s: float) -> list[can.Message]:
    """The frames of one datagram (one map, or an array of them), each stamped ``stamp_s``;
    ValueError for anything else."""
    try:
        body = msgpack.unpackb(data, raw=False)
        maps = body if type(body) is list else [body]
        return [can.Message(check=True, **{**m, "timestamp": stamp_s}) for m in maps]
    except Exception as exc:  # msgpack and can.Message raise several kinds on garbage
        raise ValueError(f"not python-can frames: {type(exc).__name__}: {exc}") from None


class LoopbackUdpMulticastBus(UdpMulticastBus):
    """python-can's ``udp_multicast`` bus (same wire format, plus several frames in one datagram),
    confined to loopback."""

    def __init__(self, channel: str = UdpMulticastBus.DEFAULT_GROUP_IPv4, port: int = 43113,
                 hop_limit: int = 1, **kwargs: object) -> None:
        can.BusABC.__init__(self, channel, **kwargs)
        try:
            self._multicast = _LoopbackGroup(channel, port, hop_limit)
        except can.CanInitializationError as exc:
            raise can.CanInitializationError(
                f"udp_multicast on loopback needs an IPv4 group such as python-can's default "
                f"{UdpMulticastBus.DEFAULT_GROUP_IPv4}; got {channel!r} ({exc})") from None
        self._can_protocol = can.CanProtocol.CAN_FD
        self._pending: deque[can.Message] = deque()  # the rest of a datagram that carried several frames
        self.undecodable = 0

    def send_all(self, messages: list[can.Message]) -> None:
        """Several frames in one datagram, in order."""
        self._multicast.send(pack_frames(messages))

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        while not self._pending:
            result = self._multicast.recv(timeout)
            if not result:
                return None, False
            data, _, stamp_s = result
            try:
                self._pending.extend(unpack_frames(data, stamp_s))
            except ValueError:
                self.undecodable += 1  # counted and dropped: python-can's recv waits on for a frame
                return None, False
        return self._pending.popleft(), False

    def drain(self) -> list[can.Message]:
        """Every frame waiting, oldest first, without blocking; a datagram that carries no
        python-can frame is counted (``undecodable``) and dropped."""
        out = list(self._pending)
        self._pending.clear()
        while (result := self._multicast.recv(0.0)) is not None:
            try:
                out.extend(unpack_frames(result[0], result[2]))
            except ValueError:
                self.undecodable += 1
        return out
