"""Fuzz targets: bytes in, and an oracle written from docs/protocol.md and the DBC, not from the
decoders. A target may reject (DecodeError, FrameError, ConfigError); any other exception is a
crash; an accepted input the oracle calls invalid is a bug ("invalid input accepted")."""

import math

import msgpack

from common.config import ConfigError, dump_toml, from_mapping, loads_toml, to_mapping
from common.messages import VERSION, Command, DecodeError, State
from common.law_config import ControlLawConfig
from slave.can_codec import FrameError
from slave.devices import devices_for

DEVICES = devices_for(None)
# teleforce's own frames, by their DBC ids (slave/teleforce.dbc)
VALVE_CMD, STROKE, PRESSURE_CAP, PRESSURE_ROD, VALVE_STATUS = 0x100, 0x200, 0x210, 0x211, 0x300
U63 = (1 << 63) - 1


def _int(v, lo, hi):
    return type(v) is int and lo <= v <= hi


def _num(v, lo, hi):
    return type(v) in (int, float) and math.isfinite(v) and lo <= v <= hi


def _nums(v, lo, hi):
    return type(v) is list and len(v) == 4 and all(_num(x, lo, hi) for x in v)


def _str(v, n=64):
    return type(v) is str and len(v) <= n


def command_is_valid(body) -> bool:
    keys = {"v", "seq", "master", "stamp_ns", "y_m", "enable", "estop", "rtt_ms", "release", "state_seq", "guard"}
    return (type(body) is dict and set(body) == keys and body["v"] == VERSION and type(body["v"]) is int
            and _int(body["seq"], 0, U63) and _str(body["master"]) and _int(body["stamp_ns"], 0, U63)
            and _nums(body["y_m"], -1.0, 1.0) and all(type(body[k]) is bool for k in ("enable", "estop", "release", "guard"))
            and _num(body["rtt_ms"], -1.0, 1e7) and _int(body["state_seq"], -1, U63))


def state_is_valid(body) -> bool:
    keys = {"v", "seq", "slave", "stamp_ns", "cmd_seq", "cmd_stamp_ns", "cmd_rx_ns", "hold_ns", "y_s_m",
            "ydot_s_mps", "p_c_pa", "p_r_pa", "f_s_n", "d_m", "spool", "safety", "faults", "owner", "cmd_master", "guard_holding", "contact_d_m",
            "recent_seqs", "recent_holds_us"}
    return (type(body) is dict and set(body) == keys and body["v"] == VERSION and type(body["v"]) is int
            and _int(body["seq"], 0, U63) and _str(body["slave"]) and _int(body["stamp_ns"], 0, U63)
            and _int(body["cmd_seq"], -1, U63) and all(_int(body[k], 0, U63) for k in ("cmd_stamp_ns", "cmd_rx_ns", "hold_ns"))
            and _nums(body["y_s_m"], -10, 10) and _nums(body["ydot_s_mps"], -100, 100)
            and _nums(body["p_c_pa"], 0, 1e9) and _nums(body["p_r_pa"], 0, 1e9) and _nums(body["f_s_n"], -1e7, 1e7)
            and _num(body["d_m"], -10, 10) and _nums(body["spool"], -1, 1) and _str(body["safety"])
            and type(body["faults"]) is list and len(body["faults"]) <= 16 and all(_str(f) for f in body["faults"])
            and _str(body["owner"]) and _str(body["cmd_master"]) and type(body["guard_holding"]) is bool
            and _num(body["contact_d_m"], -1, 10)
            and all(type(body[k]) is list and len(body[k]) <= 16 and all(_int(x, 0, U63) for x in body[k])
                    for k in ("recent_seqs", "recent_holds_us"))
            and len(body["recent_seqs"]) == len(body["recent_holds_us"]))


def message(data: bytes) -> None:
    """Command and State decoders on any payload."""
    for cls, valid in ((Command, command_is_valid), (State, state_is_valid)):
        try:
            msg = cls.decode(data)
        except DecodeError:
            continue
        assert len(data) <= 4096, "an oversized payload was accepted"
        body = msgpack.unpackb(data, raw=False, strict_map_key=True)
        assert valid(body), f"invalid {cls.__name__} accepted: {body!r}"
        assert cls.decode(msg.encode()) == msg  # what it accepted, it writes back the same


def _crc8(data: bytes) -> int:
    crc = 0xFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def _signed12(word: int, start: int) -> int:
    raw = (word >> start) & 0xFFF
    return raw - 0x1000 if raw & 0x800 else raw


def can_frame(data: bytes) -> None:
    """The machine profile's decoders (teleforce's own) on any frame: byte 0 picks the frame id,
    the rest is the payload; the valve drivers' for VALVE_CMD, the slave's for the others."""
    if not data:
        return
    ids = (VALVE_CMD, STROKE, PRESSURE_CAP, PRESSURE_ROD, VALVE_STATUS, 0x7FF)
    frame_id, payload = ids[data[0] % len(ids)], data[1:]
    if frame_id == VALVE_CMD:
        try:
            cmd = DEVICES.decode_command(frame_id, payload)
        except FrameError:
            return
        word = int.from_bytes(payload, "little")
        assert len(payload) == 8 and _crc8(payload[:7]) == payload[7], "a valve frame with a bad CRC was accepted"
        raws = [_signed12(word, 12 * k) for k in range(4)]
        assert all(-2047 <= r <= 2047 for r in raws), f"an out-of-range spool was accepted: {raws}"
        assert all(-1.0 <= u <= 1.0 and math.isfinite(u) for u in cmd.spools)
        return
    try:
        readings = DEVICES.decode(frame_id, payload)
    except FrameError:
        return
    if not readings:
        assert frame_id not in (STROKE, PRESSURE_CAP, PRESSURE_ROD, VALVE_STATUS), "a known frame was ignored"
        return
    assert frame_id in (STROKE, PRESSURE_CAP, PRESSURE_ROD, VALVE_STATUS), "an unknown frame was accepted"
    assert len(payload) == 8, "a frame of the wrong length was accepted"
    for kind, _, value in readings:
        if kind == "status":
            assert isinstance(value, str) and value, value
            continue
        hi = {"stroke": 0.65535, "spool_actual": 2048 / 2047}.get(kind, 65535000.0)  # 12 bits signed: raw -2048
        lo = -hi if kind == "spool_actual" else 0.0
        assert math.isfinite(value) and lo - 1e-9 <= value <= hi + 1e-9, (kind, value)


def law_config(data: bytes) -> None:
    """The config loader (TOML text → the control law's config) on any text."""
    try:
        cfg = from_mapping(ControlLawConfig, loads_toml(data).get("law", {}), "law")
    except ConfigError:
        return
    floats = [v for v in to_mapping(cfg).values() if isinstance(v, float)]
    assert all(math.isfinite(v) for v in floats), "a non-finite parameter was accepted"
    assert cfg.mode in ("conventional", "improved") and 0.0 <= cfg.t_s < 1.0 and 0.0 < cfg.t_g <= 1.0
    assert cfg.f_e_max_n > 0.0 > cfg.f_c_max_n and cfg.tau_0r_nm > 0.0 and cfg.d_t_m > 0.0 and cfg.f_st_n > 0.0
    assert min(cfg.y_0m_m, cfg.y_0s_m, cfg.ydot_0s_mps) > 0.0 and cfg.k_tm_max >= 1 and cfg.k_p >= 0.0
    assert cfg.f_pre.expand_n[2] >= 0.0 >= cfg.f_pre.contract_n[2]
    again = from_mapping(ControlLawConfig, loads_toml(dump_toml({"law": to_mapping(cfg)}).encode())["law"], "law")
    assert again == cfg, "an accepted config does not survive writing and reading back"


def plant_file(data: bytes) -> None:
    """The plant loader on any text: refused by name, or a plant within its bounds that runs."""
    from slave.sim.machine import SimulatedMachine
    from slave.sim.plant import dumps_plant, loads_plant

    try:
        plant = loads_plant(data.decode("utf-8"), "fuzz")
    except (ConfigError, UnicodeDecodeError):
        return
    assert loads_plant(dumps_plant(plant)) == plant, "an accepted plant does not survive writing and reading back"
    machine = SimulatedMachine(plant)
    machine.command([0.5, -0.5, 0.5, -0.5])
    machine.advance(0.05)
    stroke, p_c, p_r = machine.sense()
    assert all(math.isfinite(float(v)) for v in (*stroke, *p_c, *p_r)), "an accepted plant steps to a non-finite state"


TARGETS = {"message": message, "can_frame": can_frame, "law_config": law_config, "plant_file": plant_file}
