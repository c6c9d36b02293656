"""``teleforce slave``: the machine-side process. Zenoh on one side, the CAN bus on the other.

A fixed-rate loop (100 Hz by default): newest command from Zenoh, sensor frames from CAN, ``SlaveCore``'s
cycle, the valve-command frames out on CAN (as the machine profile says: ``slave.devices``), the state out on Zenoh, a latency
report twice a second. Valves go neutral on the way out, whatever ends the loop.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from pathlib import Path

from common.keys import Keys
from common.messages import Event, LatencyReport
from common.rate import Rate, settle
from common.transport import ZenohConfig, open_session
from slave.can_bus import CanConfig, CanPort
from slave.devices import devices_for
from slave.readings import MachineDevices
from slave.core import NEUTRAL, SlaveConfig, SlaveCore

log = logging.getLogger("teleforce.slave")
STALL_S = 0.05  # a cycle gap longer than the valve drivers' timeout: the drivers have gone neutral


def run_slave(cfg: SlaveConfig, zenoh_cfg: ZenohConfig, can_cfg: CanConfig, keys: Keys,
              stop: threading.Event, stats_path: Path | None = None,
              devices: MachineDevices | None = None) -> dict:
    devices = devices or devices_for(None)
    core = SlaveCore(cfg, devices)
    source = f"slave/{cfg.slave_id}"
    with open_session(zenoh_cfg) as session, CanPort(can_cfg) as port:
        cmd_inbox = session.inbox(keys.cmd)
        estop_inbox = session.inbox(keys.estop)
        state_pub = session.publisher(keys.state)
        latency_pub = session.publisher(keys.latency("slave"), real_time=False)
        event_pub = session.publisher(keys.event, real_time=False)
        session.token(keys.alive("slave", cfg.slave_id))
        gone = session.departures(keys.alive_all("master"))  # masters whose liveliness token went
        rate = Rate(1.0 / cfg.rate_hz)
        last_report = time.monotonic()
        last_faults: tuple[str, ...] = core.faults
        log.info("slave %s: %s, CAN %s %s, machine profile %s", cfg.slave_id, zenoh_cfg.listen or zenoh_cfg.connect,
                 can_cfg.interface, can_cfg.channel, devices.profile.name)
        def stats(now: float) -> dict:
            return {**core.stats(), "loop": rate.summary(now), "bus_load": round(port.bus_load(), 4)}

        settle()
        previous = time.monotonic()
        try:
            while not stop.is_set():
                now = rate.wait()
                now_ns = time.monotonic_ns()
                if now - previous > STALL_S:
                    core.stalled(now - previous)
                previous = now
                core.on_commands(cmd_inbox.take_all())
                for payload, _ in estop_inbox.take_all():
                    core.on_estop(payload)
                for frame_id, data, stamp_s in port.drain():
                    core.on_frame(now_ns, frame_id, data, stamp_s)
                while gone:
                    core.owner_gone(gone.popleft().rsplit("/", 1)[-1])
                spools, transition = core.step(now_ns, rate.period_s)
                port.send_all(devices.command_frames(spools, now))
                state, payload = core.encode_state(time.monotonic_ns)  # stamped as it leaves: the hold is exact
                state_pub.put(payload)
                if transition is not None or core.faults != last_faults:
                    # Every transition, and every change of what a stop waits for, is an event.
                    reason = ", ".join(core.faults) or "all clear"
                    rtt = core.cmd.rtt_ms if core.cmd else -1.0
                    log.info("%s: %s (cmd seq %d, RTT %.2f ms)", core.latch.state, reason, state.cmd_seq, rtt)
                    event_pub.put(Event(source, now_ns, core.latch.state, reason[:256], state.cmd_seq, rtt).encode())
                    last_faults = core.faults
                for notice in core.notices():  # ownership changes and refused masters
                    log.info("%s: %s", notice.kind, notice.reason)
                    event_pub.put(Event(source, now_ns, notice.kind, notice.reason[:256], state.cmd_seq,
                                        core.cmd.rtt_ms if core.cmd else -1.0).encode())
                if now - last_report >= 0.5:
                    last_report = now
                    latency_pub.put(LatencyReport("slave", now_ns, stats(now)).encode())
        finally:
            for _ in range(3):  # neutral on the way out; the valve drivers time out anyway
                port.send_all(devices.command_frames(NEUTRAL))
            final = stats(time.monotonic())
    if stats_path is not None:
        stats_path.write_text(json.dumps(final, indent=2) + "\n")
    return final
