"""A real-time publisher whose host stalls loses no sample (real Zenoh sessions, separate processes).

Zenoh's default real-time queue of 2 batches per link drops samples when the link's sender is held
off for two periods while the loop publishes on (the soak's recorder lost states so); teleforce holds 16.
"""

import json
import shutil
import subprocess
import sys
import time

import pytest

from common.transport import ZenohConfig, build_config, open_session
from conftest import free_tcp_port
from teleforce.launch import may_realtime

PUBLISHER = """
import os, struct, sys, time
from common.transport import ZenohConfig, open_session
with open_session(ZenohConfig(listen=(sys.argv[1],), real_time_queue=int(sys.argv[3]))) as s:
    pub = s.publisher("stall/state")
    while not pub.matching:
        time.sleep(0.01)
    for tid in map(int, os.listdir("/proc/self/task")):  # Zenoh's threads below the hog, this one above it
        if tid != os.getpid():
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(10))
    t0 = time.monotonic()
    for n in range(1, int(sys.argv[2]) + 1):  # 200 Hz on an absolute schedule, as the slave's loop
        pub.put(struct.pack("<q", n) + bytes(150))
        time.sleep(max(0.0, t0 + n * 0.005 - time.monotonic()))
    time.sleep(0.5)
"""

# On the publisher's core, between its loop and its Zenoh threads, busy for 25 ms every 0.3 s: the
# loop publishes on time while the link's sender is held off, as the soak's slave was.
HOG = "import time\nend = time.monotonic() + {s}\nwhile time.monotonic() < end:\n" \
      "    e = time.monotonic() + 0.025\n    while time.monotonic() < e: pass\n    time.sleep(0.3)\n"


def test_sessions_hold_sixteen_real_time_batches_per_link():
    conf = build_config(ZenohConfig())
    assert json.loads(conf.get_json("transport/link/tx/queue/size/real_time")) == 16
    with pytest.raises(ValueError, match="1..16"):
        ZenohConfig(real_time_queue=17)


def test_sessions_use_small_batches():
    assert json.loads(build_config(ZenohConfig()).get_json("transport/link/tx/batch_size")) == 8192
    with pytest.raises(ValueError, match="batch_bytes"):
        ZenohConfig(batch_bytes=70000)


@pytest.mark.skipif(not (shutil.which("chrt") and shutil.which("taskset") and may_realtime(30)),
                    reason="needs SCHED_FIFO (root or RLIMIT_RTPRIO)")
@pytest.mark.long
@pytest.mark.parametrize("queue", [2, 16])
def test_a_publisher_whose_sender_is_held_off_loses_no_sample_with_sixteen_batches(queue):
    endpoint, n = f"tcp/127.0.0.1:{free_tcp_port()}", 1200  # 6 s
    seen: set[int] = set()
    on_cpu0 = ["taskset", "-c", "0", "chrt", "--fifo"]
    pub = subprocess.Popen([*on_cpu0, "30", sys.executable, "-c", PUBLISHER, endpoint, str(n), str(queue)])
    hog = None
    try:
        with open_session(ZenohConfig(connect=(endpoint,))) as session:
            session.subscribe("stall/state", lambda _key, payload: seen.add(int.from_bytes(payload[:8], "little")))
            time.sleep(1.0)
            hog = subprocess.Popen([*on_cpu0, "20", sys.executable, "-c", HOG.format(s=4.0)])
            assert pub.wait(timeout=30) == 0
    finally:
        for p in (pub, hog):
            if p is not None and p.poll() is None:
                p.kill()
            if p is not None:
                p.wait()
    assert seen and max(seen) == n
    missing = sorted(set(range(min(seen), n + 1)) - seen)
    if queue == 2:  # Zenoh's default: the hazard this test stands for is real
        assert len(missing) >= 10, f"{len(missing)} lost with Zenoh's 2 batches: the stalls did not bite"
    else:
        assert not missing, f"{len(missing)} samples lost: {missing[:20]}"
