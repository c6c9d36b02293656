"""A publisher's ``matching`` follows subscribers that come and go (real Zenoh sessions, two processes).

The loops publish a display's messages only while someone listens, asking on every state; the
answer comes from a matching listener declared at the first ask.
"""

import subprocess
import sys

from common.transport import ZenohConfig, open_session
from conftest import free_tcp_port, wait_for

SUBSCRIBER = """
import sys, time
from common.transport import ZenohConfig, open_session
with open_session(ZenohConfig(connect=(sys.argv[1],))) as s:
    s.subscribe("matching/topic", lambda key, payload: None)
    print("ready", flush=True)
    time.sleep(60)
"""


def test_matching_follows_a_subscriber_in_another_process():
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with open_session(ZenohConfig(listen=(endpoint,))) as session:
        pub = session.publisher("matching/topic", real_time=False)
        assert pub.matching is False  # nobody yet: the first ask declares the listener
        for _ in range(2):  # a subscriber comes and goes, twice
            sub = subprocess.Popen([sys.executable, "-c", SUBSCRIBER, endpoint], stdout=subprocess.PIPE, text=True)
            try:
                assert sub.stdout.readline().strip() == "ready"
                wait_for(lambda: pub.matching, 10.0, "the subscriber's match")
            finally:
                sub.kill()
                sub.wait()
            wait_for(lambda: not pub.matching, 10.0, "the match to end")  # its session's socket closed with it
