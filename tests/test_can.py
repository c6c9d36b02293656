"""CAN frames through the DBC, the CRC, the valve drivers' own fail-safe, the bus on loopback."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from slave.can_bus import CanConfig, CanPort
from slave.can_codec import FrameError, FrameLayout, crc8_j1850, frame_bits
from slave.devices import devices_for
from slave.sim.valve_driver import ValveDriver

DEVICES = devices_for(None)  # teleforce's own profile
VALVE_CMD, VALVE_STATUS = 0x100, 0x300


def valve_cmd(spools, alive):
    """A VALVE_CMD frame with the given alive counter (the sender steps its own: set it first)."""
    DEVICES.commands[VALVE_CMD].counter = (alive - 1) % 16
    return DEVICES.command_frames(spools)[0].data


def driver():
    return ValveDriver(lambda data: DEVICES.decode_command(VALVE_CMD, data), 4)


def test_crc8_j1850_check_value():
    assert crc8_j1850(b"123456789") == 0x4B


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_frame_layouts_give_cantools_bytes_and_values(data):
    """The codec's direct packing against cantools itself, every frame of the DBC: random values
    inside each signal's range encode to the same bytes, random bytes decode to the same values."""
    msg = DEVICES.db.get_message_by_name(data.draw(st.sampled_from([m.name for m in DEVICES.db.messages])))
    layout = FrameLayout(msg)
    values = {s.name: data.draw(st.floats(s.minimum, s.maximum) if s.scale % 1 else
                                st.integers(int(s.minimum), int(s.maximum)), label=s.name) for s in msg.signals}
    assert layout.encode(values) == msg.encode(values, scaling=True, strict=False)
    raw = data.draw(st.binary(min_size=msg.length, max_size=msg.length))
    assert layout.decode(raw) == msg.decode(raw, decode_choices=False)


def test_valve_command_round_trip_and_quantisation():
    data = valve_cmd([0.5, -1.0, 0.0, 1.0], alive=9)
    cmd = DEVICES.decode_command(VALVE_CMD, data)
    assert cmd.alive == 9 and cmd.spools == pytest.approx((0.5, -1.0, 0.0, 1.0), abs=1 / 2047)
    assert DEVICES.decode_command(VALVE_CMD, valve_cmd([0.0] * 4, 0)).spools == (0.0,) * 4
    assert DEVICES.decode_command(VALVE_CMD, valve_cmd([0.0] * 4, 0)).alive == 0


@pytest.mark.parametrize("corrupt, reason", [
    (lambda d: d[:7] + bytes([d[7] ^ 1]), "bad crc"),
    (lambda d: bytes([d[0] ^ 0x10]) + d[1:], "bad crc"),
    (lambda d: d[:6], "bad length"),
])
def test_corrupt_valve_frames_are_refused(corrupt, reason):
    with pytest.raises(FrameError) as info:
        DEVICES.decode_command(VALVE_CMD, corrupt(valve_cmd([0.3, 0, 0, 0], 1)))
    assert info.value.reason == reason


def test_sensor_frames_round_trip_and_clip():
    frames = DEVICES.sensor_frames([0.1, 0.2, 0.3, 0.9], [1e6, 2e6, 3e6, 1e9], [0.0, 0.0, 0.0, -5.0])
    decoded = {}
    for f in frames:
        for kind, axis, value in DEVICES.decode(f.frame_id, f.data):
            decoded.setdefault(kind, [0.0] * 4)[axis] = value
    assert decoded["stroke"] == pytest.approx((0.1, 0.2, 0.3, 0.65535))
    assert decoded["p_cap"][3] == 65535000.0 and decoded["p_rod"][3] == 0.0


def test_valve_status_round_trip():
    (frame,) = DEVICES.status_frames(["neutral_crc"] * 4, (0.1, 0.0, 0.0, -0.2), 3)
    back = DEVICES.db.decode_message(frame.frame_id, frame.data)
    assert back["driver_state"] == "neutral_crc" and back["rejected_frames"] == 3
    readings = DEVICES.decode(frame.frame_id, frame.data)
    assert {v for k, _, v in readings if k == "status"} == {"neutral_crc"}
    assert [v for k, _, v in readings if k == "spool_actual"] == pytest.approx((0.1, 0.0, 0.0, -0.2), abs=1e-3)


def test_frame_bits_worst_case():
    assert frame_bits(8) == 135  # 98 stuffed-region bits + 24 stuff bits + 13


class TestValveDriver:
    def frame(self, spools, alive):
        return valve_cmd(spools, alive)

    def test_fresh_commands_drive_the_spools(self):
        d = driver()
        assert d.tick(0.0) == (0.0,) * 4 and d.state == "neutral_timeout"
        d.on_frame(0.0, self.frame([0.5, 0, 0, 0], 1))
        assert d.tick(0.01)[0] == pytest.approx(0.5, abs=1e-3) and d.state == "active"

    def test_timeout_goes_neutral(self):
        d = driver()
        d.on_frame(0.0, self.frame([0.5, 0, 0, 0], 1))
        assert d.tick(0.049)[0] > 0
        assert d.tick(0.051) == (0.0,) * 4 and d.state == "neutral_timeout"

    def test_stalled_alive_counter_goes_neutral(self):
        d = driver()
        for k, alive in enumerate((1, 2, 2, 2)):
            d.on_frame(0.005 * k, self.frame([0.5, 0, 0, 0], alive))
        assert d.tick(0.02) == (0.0,) * 4 and d.state == "neutral_alive"
        d.on_frame(0.025, self.frame([0.5, 0, 0, 0], 3))  # counting again
        assert d.tick(0.026)[0] > 0

    def test_bad_crc_goes_neutral_and_is_counted(self):
        d = driver()
        d.on_frame(0.0, self.frame([0.5, 0, 0, 0], 1))
        bad = bytearray(self.frame([0.9, 0, 0, 0], 2))
        bad[7] ^= 0xFF
        d.on_frame(0.005, bytes(bad))
        assert d.tick(0.006) == (0.0,) * 4 and d.state == "neutral_crc" and d.rejected == 1


def test_virtual_bus_in_one_process_counts_load():
    cfg = CanConfig(interface="virtual", channel="tf-test")
    with CanPort(cfg) as a, CanPort(cfg) as b:
        for k in range(10):
            a.send(0x100, valve_cmd([0.1, 0, 0, 0], k))
        frames = b.drain()
        assert len(frames) == 10 and frames[0][0] == 0x100
        assert b.bus_load() == pytest.approx(10 * 135 / 500_000, rel=1e-6)


def test_udp_multicast_on_loopback_between_ports():
    cfg = CanConfig(port=47123)
    with CanPort(cfg) as a, CanPort(cfg) as b:
        a.send(0x200, bytes(8))
        frame = b.recv(timeout_s=1.0)
        assert frame is not None and frame[0] == 0x200 and frame[2] > 0


def test_udp_multicast_drain_polls_without_blocking():
    """drain() reads what is waiting, with each frame's kernel stamp, and returns at once on an
    empty bus (the non-blocking poll)."""
    import time

    cfg = CanConfig(port=47125)
    with CanPort(cfg) as a, CanPort(cfg) as b:
        assert b.drain() == []
        for k in range(3):
            a.send(0x200 + k, bytes([k] * 8))
        time.sleep(0.05)
        frames = b.drain()
        assert [f[0] for f in frames] == [0x200, 0x201, 0x202] and frames[2][1] == bytes([2] * 8)
        assert frames[0][2] <= frames[1][2] <= frames[2][2] and abs(frames[0][2] - time.time()) < 5.0
        assert b.drain() == []
        assert a.drain() == []  # as on socketcan, a node does not receive its own frames
        assert a.sent == 3 and b.received == 3
        assert a.drain() == []  # as on socketcan, a node does not receive its own frames
        assert a.sent == 3 and b.received == 3


def test_a_nodes_own_datagrams_are_dropped_in_the_kernel():
    """The socket filter: a node's receiving socket never holds its own frames (its drain makes
    no read for them), while the other node's frames and a plain python-can node's still come."""
    import time

    import can

    cfg = CanConfig(port=47131)
    with CanPort(cfg) as a, CanPort(cfg) as b, \
            can.Bus(interface="udp_multicast_lo", channel=cfg.channel, port=cfg.port) as plain:
        group = a._bus._multicast
        assert group.own_filtered
        for k in range(3):
            a.send(0x300 + k, bytes([k] * 8))
        a.send_all([(0x310, bytes(8), False), (0x311, bytes(8), False)])
        time.sleep(0.05)
        with pytest.raises(BlockingIOError):  # nothing queued at all, not merely skipped
            group._socket.recvmsg(group.max_buffer, group.received_ancillary_buffer_size)
        assert [f[0] for f in b.drain()] == [0x300, 0x301, 0x302, 0x310, 0x311]
        b.send(0x320, bytes(8))
        plain.send(can.Message(arbitration_id=0x321, data=bytes(8), is_extended_id=False))
        time.sleep(0.05)
        assert [f[0] for f in a.drain()] == [0x320, 0x321]


def test_a_cycles_frames_go_in_one_datagram_that_python_can_reads_frame_by_frame():
    """send_all on the simulated bus: one datagram (an array of python-can's message maps), read
    back in order by a port's drain and, frame by frame, by any python-can program through the
    udp_multicast_lo interface; one frame alone stays python-can's own datagram."""
    import time

    import can
    import msgpack
    from can.interfaces.udp_multicast.utils import pack_message

    from slave.can_bus import _as_map, pack_frames

    cfg = CanConfig(port=47127)
    outside = can.Bus(interface="udp_multicast_lo", channel=cfg.channel, port=cfg.port)
    try:
        with CanPort(cfg) as a, CanPort(cfg) as b:
            frames = [(0x300 + k, bytes([k] * (k + 1)), k == 2) for k in range(4)]
            assert a.send_all(frames) == 4 and a.sent == 4
            time.sleep(0.05)
            got = b.drain()
            assert [(i, d) for i, d, _ in got] == [(i, d) for i, d, _ in frames]
            assert len({stamp for _, _, stamp in got}) == 1  # one datagram, one kernel stamp
            seen = [outside.recv(timeout=1.0) for _ in frames]
            assert [(m.arbitration_id, bytes(m.data), m.is_extended_id) for m in seen] == frames
            assert b.bus_load() == a.bus_load() > 0.0
    finally:
        outside.shutdown()
    one = can.Message(arbitration_id=0x123, data=b"\x01\x02", is_extended_id=False)
    assert pack_frames([one]) == pack_message(one)
    assert msgpack.unpackb(pack_frames([one, one]), raw=False) == [msgpack.unpackb(pack_message(one), raw=False)] * 2
    assert _as_map(one).keys() == msgpack.unpackb(pack_message(one), raw=False).keys()


def test_a_datagram_that_is_no_frame_is_counted_and_dropped():
    import socket
    import time

    cfg = CanConfig(port=47129)
    with CanPort(cfg) as a, CanPort(cfg) as b:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton("127.0.0.1"))
            for junk in (b"\xc1garbage", b"\x93\x01\x02\x03", b"\x81\xa1x\x01"):
                s.sendto(junk, (cfg.channel, cfg.port))
        a.send(0x201, bytes(8))
        time.sleep(0.05)
        assert [f[0] for f in b.drain()] == [0x201] and b.undecodable == 3
        s2 = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s2.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton("127.0.0.1"))
        s2.sendto(b"\xc1", (cfg.channel, cfg.port))
        s2.close()
        a.send(0x202, bytes(8))
        frame = b.recv(timeout_s=1.0)  # the blocking read skips it too
        assert frame is not None and frame[0] == 0x202 and b.undecodable == 4


def test_send_all_on_a_bus_without_datagrams_sends_frame_by_frame():
    cfg = CanConfig(interface="virtual", channel="tf-send-all")
    with CanPort(cfg) as a, CanPort(cfg) as b:
        assert a.send_all([(0x100, bytes(8), False), (0x101, bytes(2), False)]) == 2
        assert [f[0] for f in b.drain()] == [0x100, 0x101]


def test_bad_can_config_is_refused():
    from common.config import ConfigError

    with pytest.raises(ConfigError):
        CanConfig(interface="pcan")
