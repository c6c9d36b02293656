"""`bench cpu --floor`'s nodes: each does its node's I/O, on the node's keys and bus, at its rate,
and stops on SIGINT (real Zenoh sessions in two processes, the real simulated CAN bus)."""

import contextlib
import signal
import subprocess
import sys
import time

from common.keys import Keys
from common.messages import Command, State
from common.transport import ZenohConfig, open_session
from master.core import MasterConfig
from conftest import free_can_port, free_tcp_port, wait_for
from slave.can_bus import CanConfig, CanPort
from slave.core import SlaveConfig

FLOOR = [sys.executable, "-m", "teleforce.bench.floor"]


def _stop(proc: subprocess.Popen) -> int:
    proc.send_signal(signal.SIGINT)
    return proc.wait(timeout=15)


def test_the_slaves_io_alone_takes_commands_drains_the_bus_and_puts_states_at_its_rate():
    endpoint, can_port, keys = f"tcp/127.0.0.1:{free_tcp_port()}", free_can_port(), Keys()
    proc = subprocess.Popen([*FLOOR, "slave", "--listen", endpoint, "--can-port", str(can_port)],
                            stderr=subprocess.PIPE, text=True)
    try:
        with open_session(ZenohConfig(connect=(endpoint,))) as session, CanPort(CanConfig(port=can_port)) as bus:
            states = session.inbox(keys.state)
            cmd_pub = session.publisher(keys.cmd)
            got: list = []
            wait_for(lambda: bool(got.extend(states.take_all()) or len(got) >= 5), 20, "the floor slave's states")
            assert isinstance(State.decode(got[-1][0]), State)
            got.clear()
            t0 = time.monotonic()
            for k in range(40):
                cmd_pub.put(Command(k + 1, "master", time.monotonic_ns(), (0.0,) * 4, True, False, -1.0).encode())
                time.sleep(0.01)
            elapsed = time.monotonic() - t0
            got += states.take_all()
            hz = SlaveConfig().rate_hz
            assert 0.5 * elapsed * hz <= len(got) <= 1.5 * elapsed * hz + 5  # its rate, on a shared host
            frames = bus.drain()
            assert frames and {frame_id for frame_id, _, _ in frames} == {0x100}  # the valve command frame
        assert _stop(proc) == 0, proc.stderr.read()[-2000:]
    finally:
        if proc.poll() is None:
            proc.kill()


@contextlib.contextmanager
def _floor_master(*flags):
    """A floor master connected to a session of this process: (the session, its command inbox,
    the process), which must stop cleanly on SIGINT."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with open_session(ZenohConfig(listen=(endpoint,))) as session:
        commands = session.inbox(Keys().cmd)
        proc = subprocess.Popen([*FLOOR, "master", "--connect", endpoint, *flags], stderr=subprocess.PIPE, text=True)
        try:
            yield session, commands, proc
            assert _stop(proc) == 0, proc.stderr.read()[-2000:]
        finally:
            if proc.poll() is None:
                proc.kill()


def test_the_masters_io_alone_puts_commands_at_the_masters_rate():
    with _floor_master() as (_, commands, _):
        got: list = []
        wait_for(lambda: bool(got.extend(commands.take_all()) or len(got) >= 5), 20, "the floor master's commands")
        assert isinstance(Command.decode(got[-1][0]), Command)
        got.clear()
        t0 = time.monotonic()
        time.sleep(0.4)
        got += commands.take_all()
        elapsed = time.monotonic() - t0
        hz = MasterConfig().rate_hz / MasterConfig().command_every  # a command every second 2 ms cycle
        assert 0.5 * elapsed * hz <= len(got) <= 1.5 * elapsed * hz + 5


def test_the_masters_io_alone_may_read_states_without_commanding():
    alive: list = []
    with _floor_master("--command-every", "0") as (session, commands, _):
        session.watch_alive(Keys().alive("master", "master"), lambda key, up: alive.append(up))
        wait_for(lambda: True in alive, 20, "the floor master's liveliness token")
        time.sleep(0.3)
        assert commands.take_all() == []


def test_the_floor_refuses_a_missing_endpoint_and_profiles():
    bad = subprocess.run([*FLOOR, "slave"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "slave needs --listen" in bad.stderr
    bad = subprocess.run([*FLOOR, "master", "--connect", "tcp/127.0.0.1:9", "--command-every", "-1"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--command-every" in bad.stderr
    bad = subprocess.run([sys.executable, "-m", "teleforce.cli", "bench", "cpu", "--floor", "--profiles", "j1939"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode != 0 and "--floor" in bad.stderr and "Traceback" not in bad.stderr
