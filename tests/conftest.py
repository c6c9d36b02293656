"""Helpers for tests that start real teleforce processes (subprocess: never fork after Zenoh)."""

import gc
import random
import shutil
import signal
import socket
import subprocess
import time

import threading
from pathlib import Path

import pytest

from teleforce.lab.hostwatch import HostWatch
from teleforce.launch import ENV, role_argv

DBC = Path(__file__).resolve().parent.parent / "slave" / "teleforce.dbc"


class HostFroze(AssertionError):
    """A test failed while the host itself froze (teleforce.lab.hostwatch): rerun once (pyproject's
    ``--only-rerun HostFroze``). A second failure, or a failure with no freeze, fails."""


def pytest_addoption(parser):
    parser.addoption("--long", action="store_true",
                     help="also run the long tier (tests marked long: campaigns, soak, full-size fits and "
                          "calibrations, sweeps, benchmarks); `-m long --long` runs that tier alone")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--long"):
        return
    long = [item for item in items if item.get_closest_marker("long")]
    if long:
        config.hook.pytest_deselected(items=long)
        items[:] = [item for item in items if not item.get_closest_marker("long")]
        config.long_deselected = len(long)


def pytest_terminal_summary(terminalreporter, config):
    if getattr(config, "long_deselected", 0):
        terminalreporter.write_line(f"{config.long_deselected} tests of the long tier not run: "
                                    "`pytest --long` runs both tiers (CONTRIBUTING.md)")


def pytest_sessionstart(session):
    session.config.host_watch = HostWatch()


def pytest_sessionfinish(session):
    session.config.host_watch.close()


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    item.started_s = time.monotonic()


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item):
    try:
        return (yield)
    except AssertionError as exc:
        freeze = item.config.host_watch.worst_since(getattr(item, "started_s", 0.0))
        if freeze is None:
            raise
        raise HostFroze(f"the host froze for {freeze.gap_ms:.0f} ms during the test "
                        f"({time.monotonic() - freeze.end_s:.1f} s before it failed)") from exc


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
        # At the role's priority, as deployed: the slave's and the machine's loops before the tests' tools.
        self.procs[name] = (subprocess.Popen(role_argv(*args), stdout=log,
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
    # While the roles run, this process is often their client (a master or a listener written from
    # the protocol): its collector's full passes over the session's heap took 130-540 ms late in
    # a run, past the slave's 100 ms command timeout. Frozen, they scan only what the test adds.
    gc.freeze()
    p = Processes(tmp_path)
    try:
        yield p
    finally:
        p.stop_all()
        gc.unfreeze()
    # Shown with a failing test only (pytest's captured teardown output): what each role logged last.
    for log in sorted(tmp_path.glob("*.log")):
        print(f"--- {log.stem}, its last lines:", *log.read_text(errors="replace").splitlines()[-25:], sep="\n")


def wait_for(predicate, timeout_s, what):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


class CanRecorder:
    """An independent listener: every frame on the simulated CAN bus, decoded with the DBC by
    plain python-can and cantools, with its kernel receive stamp (wall clock, s)."""

    def __init__(self, port):
        import can
        import cantools

        self.db = cantools.database.load_file(str(DBC))
        self.bus = can.Bus(interface="udp_multicast_lo", channel="239.74.163.2", port=port)
        self.frames = []
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set():
            msg = self.bus.recv(timeout=0.1)
            if msg is not None:
                m = self.db.get_message_by_frame_id(msg.arbitration_id)
                with self.lock:
                    self.frames.append((msg.timestamp, m.name, m.decode(msg.data, decode_choices=False)))

    def first(self, name, since, predicate):
        """Receive stamp of the first ``name`` frame at or after ``since`` that satisfies predicate."""
        with self.lock:
            for t, n, v in self.frames:
                if n == name and t >= since and predicate(v):
                    return t
        return None

    def since(self, name, since):
        with self.lock:
            return [v for t, n, v in self.frames if n == name and t >= since]

    def latest(self, name):
        with self.lock:
            for t, n, v in reversed(self.frames):
                if n == name:
                    return v
        return None

    def close(self):
        self._stop.set()
        self._thread.join()
        self.bus.shutdown()


CHROMIUM, CHROMEDRIVER = shutil.which("chromium"), shutil.which("chromedriver")


def have_browser() -> bool:
    try:
        import selenium  # noqa: F401
    except ImportError:
        return False
    return bool(CHROMIUM and CHROMEDRIVER)


def start_browser(profile_dir):
    """Debian's Chromium, headless, through Selenium (no browser download)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 f"--user-data-dir={profile_dir}", "--window-size=1200,800"):
        opts.add_argument(flag)
    return webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=opts)


def open_page(driver, url: str, timeout_s: float = 20.0) -> bool:
    """Load ``url``, retrying while the server behind it is still starting; False if it never came."""
    import time

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            driver.get(url)
            return True
        except Exception:
            time.sleep(0.5)
    return False


def plain_zenoh_config(endpoint: str, listen: bool = False):
    """A zenoh-python config written from the protocol document alone: peer, explicit endpoint."""
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", f'["{endpoint}"]')
    if listen:
        conf.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/retry", "{period_init_ms: 100, period_max_ms: 500, period_increase_factor: 2}")
    return conf


def link_status(fresh: bool):
    """The status an operator device sees with the state fresh, or stale (torque must stop)."""
    from master.operator import LinkStatus

    if fresh:
        return LinkStatus(alarm="", need_reenable=False, latency_level="ok", estop_latched=False,
                          slave_safety="running", slave_faults=())
    return LinkStatus(alarm="state stale", need_reenable=True, latency_level="ok", estop_latched=False,
                      slave_safety="unknown", slave_faults=())


# -- a master started with --operator lines, driven through its stdin -------------------------------
def say(master, *lines):
    for line in lines:
        master.stdin.write(line + "\n")
    master.stdin.flush()


def engage(master, stick=0.3):
    """Like an operator: stick centred, press enable again until the link is up, then push."""
    say(master, "stick 0", "enable 0")
    for _ in range(8):
        time.sleep(0.4)
        say(master, "enable 0")
        time.sleep(0.2)
        say(master, "enable 1")
    time.sleep(0.3)  # an enabled, centred command must reach the slave before the push
    say(master, f"stick {stick}")


def finish(master):
    master.send_signal(signal.SIGINT)
    master.wait(timeout=20)
