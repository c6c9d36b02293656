"""The CANopen machine: python-canopen's remote nodes in the slave, its local nodes as the simulated
devices, frames passed between them in one process; and every device failure a CANopen machine
has stopping the machine, latched until the operator re-enables at centre."""

import pytest

from common.config import ConfigError
from common.messages import Command
from slave.core import SlaveConfig, SlaveCore
from slave.devices import devices_for
from slave.profile import PROFILES_DIR
from slave.safety import RUNNING, STOPPED
from slave.sim.devices import DeviceFaults, machine_side

MS = 1_000_000
PERIOD_S = 0.005


class Rig:
    """The slave's core and the simulated CANopen devices, one cycle at a time, on a perfect bus."""

    def __init__(self) -> None:
        self.devices = devices_for("canopen")
        self.side = machine_side(self.devices)
        self.core = SlaveCore(SlaveConfig(), self.devices)
        self.faults = DeviceFaults()
        self.t_ns = 0
        self.seq = 0
        self.spools = (0.0,) * 4
        self.transitions = []

    def cycle(self, y=0.0, enable=True):
        t_s = self.t_ns * 1e-9
        self.side.apply(self.faults)
        self.seq += 1
        self.core.on_command(self.t_ns, Command(seq=self.seq, master="m", stamp_ns=self.t_ns, y_m=(y, 0.0, 0.0, 0.0),
                                                enable=enable, estop=False, rtt_ms=0.5).encode())
        spools, transition = self.core.step(self.t_ns, PERIOD_S)
        if transition is not None:
            self.transitions.append(transition)
        for frame in self.devices.command_frames(spools, t_s):
            self.side.on_frame(t_s, frame.frame_id, frame.data)
        self.spools = self.side.spools(t_s)
        for frame in self.side.frames(t_s, [0.10, 0.12, 0.14, 0.16], [2e6, 1e6, 3e6, 4e6], [0.5e6, 0, 0, 0],
                                      self.spools):
            self.core.on_frame(self.t_ns, frame.frame_id, frame.data, t_s)
        self.t_ns += int(PERIOD_S * 1e9)
        return spools

    def run(self, seconds, **kw):
        for _ in range(int(round(seconds / PERIOD_S))):
            self.cycle(**kw)


def test_the_slave_brings_every_node_to_operational_and_drives_the_valves():
    rig = Rig()
    rig.run(0.3, y=0.0)  # NMT start, heartbeats, PDOs: the latch enables on a centred stick
    assert rig.core.latch.state == RUNNING and rig.core.faults == ()
    rig.run(0.2, y=0.5)
    assert rig.spools[0] > 0.01  # the glove's valve driver follows its setpoint
    state = rig.core.state(rig.t_ns)
    assert state.y_s_m == pytest.approx((0.10, 0.12, 0.14, 0.16), abs=1e-6)
    assert state.p_c_pa == pytest.approx((2e6, 1e6, 3e6, 4e6), abs=1e3)
    assert rig.core.device_faults == {}  # the bring-up's wait is not a fault


@pytest.mark.parametrize("inject, stops_on, counted", [
    # without power the glove's status PDO goes first (50 ms), then its heartbeat (150 ms)
    (lambda f: setattr(f, "drivers_unpowered", True), {"valve_driver_silent", "device_lost"},
     "device_lost: glove valve driver"),
    (lambda f: f.request_leave_operational(), {"device_state", "valve_driver_silent"},
     "device_state: glove valve driver"),
    (lambda f: f.request_emergency(), {"emergency"}, "emergency: glove valve driver"),
    (lambda f: setattr(f, "sensors_silent", True), {"sensor_timeout", "device_lost"},
     "device_lost: glove stroke sensor"),
])
def test_each_device_failure_stops_latched_until_a_centred_re_enable(inject, stops_on, counted):
    rig = Rig()
    rig.run(0.3)
    rig.run(0.1, y=0.4)
    inject(rig.faults)
    rig.run(0.25, y=0.4)
    assert rig.core.latch.state == STOPPED and rig.spools == [0.0] * 4
    stop = rig.transitions[-1]
    assert stop.state == STOPPED and set(stop.reasons) & stops_on, stop.reasons
    assert rig.core.device_faults.get(counted) == 1, rig.core.device_faults
    rig.faults.drivers_unpowered = rig.faults.sensors_silent = False  # the device is back
    rig.run(0.5, y=0.4)  # the stick still pushed: stays stopped
    assert rig.core.latch.state == STOPPED
    rig.run(0.5, y=0.0)  # centred and enabled: running again (a node out of OPERATIONAL restarted)
    assert rig.core.latch.state == RUNNING, rig.core.faults


def test_a_running_machine_never_restarts_a_node_itself():
    """A node that left OPERATIONAL is asked to start again only while the machine is stopped."""
    rig = Rig()
    rig.run(0.3)
    starts = []  # the latch's state at each NMT start the slave sent
    real = rig.devices.net.send_message
    rig.devices.net.send_message = lambda can_id, data, remote=False: (
        starts.append((bytes(data), rig.core.latch.state)) if can_id == 0 else None, real(can_id, data))
    rig.faults.request_leave_operational()
    rig.run(0.3, y=0.0)
    assert (bytes([0x01, 16]), STOPPED) in starts and all(state == STOPPED for _, state in starts), starts


def _canopen_profile(tmp_path, edit):
    text = (PROFILES_DIR / "canopen.toml").read_text().replace('eds = "canopen/', f'eds = "{PROFILES_DIR}/canopen/')
    path = tmp_path / "machine.toml"
    path.write_text(edit(text))
    return path


@pytest.mark.parametrize("edit, named", [
    (lambda t: t.replace('command = "16:0x6300:1"', 'command = "16:0x6302:1"'), "no object 0x6302:1"),
    (lambda t: t.replace('stroke = "48:0x6004"', 'stroke = "48:0x1017"'), "not mapped to a TPDO"),
    (lambda t: t.replace('p_cap = "33:0x9130:1"', 'p_cap = "66:0x9130:1"'), "node 66 is not among"),
    (lambda t: t.replace('canopen/stroke.eds", name = "arm', 'canopen/strok.eds", name = "arm'), "no such EDS"),
    (lambda t: t.replace("heartbeat_timeout_s = 0.15", "heartbeat_timeout = 0.15"), "heartbeat_timeout"),
])
def test_a_bad_canopen_profile_is_refused_naming_what_is_wrong(tmp_path, edit, named):
    with pytest.raises(ConfigError, match=named):
        devices_for(_canopen_profile(tmp_path, edit))


def test_malformed_frames_are_refused_and_counted_on_both_sides():
    """A short PDO, an EMCY of the wrong length, a frame for a node nobody has: the slave counts
    them as frame errors, the simulated devices refuse them; nothing crashes, no valve moves."""
    rig = Rig()
    rig.run(0.3)
    for frame_id, data in ((0x190, b"\x01"), (0x1B0, b"\x00\x01\x02"), (0x90, b"\x01\x02"), (0x1FF, b"\x00" * 8)):
        rig.core.on_frame(rig.t_ns, frame_id, data, rig.t_ns * 1e-9)
    assert sum(rig.core.frame_errors.by_reason.values()) >= 2
    for frame_id, data in ((0x210, b"\x01"), (0x27F, b"\x00" * 8), (0x000, b"\x01")):
        rig.side.on_frame(rig.t_ns * 1e-9, frame_id, data)
    rig.run(0.05)
    assert rig.spools == [0.0] * 4 and rig.side.rejected >= 1
