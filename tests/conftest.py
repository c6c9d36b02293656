"""Helpers for tests that start real teleforce processes (subprocess: never fork after Zenoh)."""

import os
import random
import signal
import socket
import subprocess
import sys
import time

import pytest

ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_can_port() -> int:
    """A UDP port for a private simulated CAN bus (tests must not share one)."""
    while True:
        port = random.randint(40000, 59000)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(("", port))
                return port
            except OSError:
                continue


class Processes:
    def __init__(self, tmp_path):
        self.tmp = tmp_path
        self.procs = {}

    def start(self, name, *args):
        log = open(self.tmp / f"{name}.log", "w")
        self.procs[name] = (subprocess.Popen([sys.executable, "-m", "teleforce.cli", *args], stdout=log,
                                             stderr=subprocess.STDOUT, env=ENV), log)
        return self.procs[name][0]

    def log(self, name):
        return (self.tmp / f"{name}.log").read_text()

    def stop(self, name, timeout=15):
        proc, log = self.procs.pop(name)
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            raise AssertionError(f"{name} did not stop on SIGINT within {timeout} s")
        finally:
            log.close()
        return proc.returncode

    def stop_all(self):
        for name in list(self.procs):
            try:
                self.stop(name)
            except AssertionError:
                pass


@pytest.fixture
def processes(tmp_path):
    p = Processes(tmp_path)
    yield p
    p.stop_all()


def wait_for(predicate, timeout_s, what):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
