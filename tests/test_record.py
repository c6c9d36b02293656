"""The recorder's rotation: every file complete and readable, nothing lost across the split."""

from mcap.reader import make_reader

from common.keys import Keys
from common.messages import Event
from teleforce.tools.record import Recorder

KEYS = Keys("ex5")


def _event(k: int) -> bytes:
    return Event("slave/s", 1_000 + k, "running", "x" * 200, k, 0.5).encode()


def test_a_rotating_recording_is_complete_files_that_together_hold_every_message(tmp_path):
    rec = Recorder(tmp_path / "run.mcap", KEYS, split_bytes=20_000)
    for k in range(600):
        rec.add(KEYS.event, _event(k))
        if k % 50 == 49:
            rec.flush()
    rec.close()
    assert len(rec.files) >= 3 and rec.files[0].name == "run-0000.mcap" and not (tmp_path / "run.mcap").exists()
    seqs = []
    for path in rec.files:
        with open(path, "rb") as fh:
            reader = make_reader(fh)
            assert reader.get_summary() is not None  # finished: summary and footer written
            seqs += [m.sequence for _, _, m in reader.iter_messages()]
    assert seqs == list(range(600))


def test_without_a_split_one_file(tmp_path):
    rec = Recorder(tmp_path / "run.mcap", KEYS)
    rec.add(KEYS.event, _event(0))
    rec.close()
    assert rec.files == [tmp_path / "run.mcap"]


def test_a_recorder_on_a_full_disk_raises_an_alarm_and_keeps_running(tmp_path):
    """/dev/full fails every write with ENOSPC: the recorder says so on the event key, once, and
    goes on (it is still alive when asked to stop)."""
    import signal
    import subprocess
    import sys
    import time

    from common.transport import ZenohConfig, open_session
    from conftest import free_tcp_port

    port = free_tcp_port()
    alarms = []
    with open_session(ZenohConfig(listen=(f"tcp/127.0.0.1:{port}",))) as session:
        session.subscribe(KEYS.event, lambda key, payload: alarms.append(Event.decode(payload)))
        pub = session.publisher(KEYS.event)
        rec = subprocess.Popen([sys.executable, "-m", "teleforce.cli", "record", "--out", "/dev/full", "--machine",
                                "ex5", "--connect", f"tcp/127.0.0.1:{port}"], stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
        deadline = time.monotonic() + 20.0
        k = 0
        while time.monotonic() < deadline and not any(a.kind == "alarm" for a in alarms):
            pub.put(_event(k))  # traffic to record: a chunk's worth fills and is written
            k += 1
            time.sleep(0.001)
        time.sleep(1.0)
        assert rec.poll() is None  # still running
        rec.send_signal(signal.SIGINT)
        out, _ = rec.communicate(timeout=20)
    mine = [a for a in alarms if a.kind == "alarm"]
    assert len(mine) == 1 and mine[0].source == "record/record" and "No space left" in mine[0].reason, (mine, out)
    assert "recording stopped" in out and "not written after the failure" in out
