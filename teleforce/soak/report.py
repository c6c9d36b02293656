"""The soak's figures: ``soak.json`` (its checks' counts at the top level) and ``soak.md`` with plots."""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from pathlib import Path

import numpy as np

from teleforce.soak.probes import cpu_percent, growth_per_hour

NEUTRAL_WITHIN_S = 2.0  # a stop this soon after an injection is that injection's trip
RECOVER_WITHIN_S = 30.0  # the operator re-enables at centre within this
RESTART_S = 2.0  # after a fault: the operator's re-enable and the link settling


def drivers_neutral(sim_log: str, t0_monotonic_s: float) -> list[float]:
    """When the simulated valve drivers went neutral on their own (soak clock), from the sim's log."""
    marker = "valve drivers neutral ("
    times = []
    for line in sim_log.splitlines():
        if marker in line and " at monotonic " in line:
            times.append(float(line.rsplit(" at monotonic ", 1)[1].split()[0]) - t0_monotonic_s)
    return times


def trips(events: list[tuple[float, str, str]], injections, end_s: float,
          neutral_by_drivers: list[float] = ()) -> list[dict]:
    """Every running → stopped transition of the slave, with its cause and what followed. A frozen
    slave says so only when it runs again: the valves went neutral when the drivers timed out."""
    out, running = [], False
    for k, (t, kind, reason) in enumerate(events):
        if kind == "running":
            running = True
            continue
        if not running:
            continue  # still stopped (the latch's own notices), or before the first start
        running = False
        # (a stop at or after the end is the soak's own shutdown, whatever was injected just before)
        inj = None if t >= end_s else next((i for i in injections if i.t_s <= t <= i.t_s + NEUTRAL_WITHIN_S), None)
        neutral = t
        if inj is not None and inj.kind == "slave_freeze":
            neutral = next((d for d in neutral_by_drivers if inj.t_s <= d <= t), t)
        restart = next((e for e in events[k + 1:] if e[1] == "running"), None)
        out.append({"t_s": round(t, 3), "cause": reason, "injected": inj.kind if inj else None,
                    "to_neutral_ms": round((neutral - inj.t_s) * 1e3, 1) if inj else None,
                    # latched: the machine stayed stopped at least until the fault was gone
                    "latched": restart is None or inj is None or restart[0] >= inj.restored_s,
                    "recovered": restart is not None and restart[0] - t <= RECOVER_WITHIN_S,
                    "recovered_after_s": round(restart[0] - t, 3) if restart else None,
                    "at_end": t >= end_s or (restart is None and end_s - t < RECOVER_WITHIN_S)})
    return out


def _faulted(t: float, injections, after_s: float) -> bool:
    """Whether ``t`` lies from an injected fault to ``after_s`` + ``RESTART_S`` after it was restored."""
    return any(i.t_s <= t <= i.restored_s + after_s + RESTART_S for i in injections)


def recorded_windows(recorded: "RoundTrips", t0_s: float, window_s: float, injections=()) -> dict[int, dict]:
    """Per window (its index), p50 and p99 of every recorded round trip in it, and how many were
    left out for a fault."""
    kept: dict[int, list[float]] = {}
    left_out: dict[int, int] = {}
    for t_ns, rtt_ms in zip(recorded.arrival_ns, recorded.rtt_ms):
        t = t_ns * 1e-9 - t0_s
        k = int(t // window_s)
        if _faulted(t, injections, 0.0):
            left_out[k] = left_out.get(k, 0) + 1
        else:
            kept.setdefault(k, []).append(rtt_ms)
    return {k: {"source": "recorded round trips", "round_trips": len(v), "round_trips_left_out": left_out.get(k, 0),
                "p50_ms": round(float(np.percentile(v, 50)), 3), "p99_ms": round(float(np.percentile(v, 99)), 3)}
            for k, v in kept.items()}


def rtt_windows(rtt: list[tuple[float, float, float]], window_s: float, injections=(),
                report_window_s: float = 5.0, recorded: "RoundTrips | None" = None, t0_s: float = 0.0) -> list[dict]:
    """Per window of the soak, the master's round trip. With ``recorded`` (every round trip the
    master measured, read back from the recording), p50 and p99 are those of all of them in the
    window; without, the median of the master's reported p50s and the largest reported p99. The
    largest reported p99 (each report's over its own 5 s) is kept beside as ``worst_5s_p99_ms``:
    one host stall of a few milliseconds sets it for the whole window. Round trips from an injected
    fault to ``RESTART_S`` after it was restored, and reports whose own 5 s hold those, are left out
    and counted: a frozen master measures its freeze."""
    windows: dict[int, list[tuple[float, float]]] = {}
    left_out: dict[int, int] = {}
    for t, p50, p99 in rtt:
        k = int(t // window_s)
        if _faulted(t, injections, report_window_s):
            left_out[k] = left_out.get(k, 0) + 1
            continue
        windows.setdefault(k, []).append((p50, p99))
    pooled = recorded_windows(recorded, t0_s, window_s, injections) if recorded is not None else {}
    out = []
    for k, v in sorted(windows.items()):
        w = {"from_s": k * window_s, "reports": len(v), "left_out": left_out.get(k, 0),
             "worst_5s_p99_ms": round(max(b for _, b in v), 3)}
        w.update(pooled.get(k) or {"source": "reports", "p50_ms": round(float(np.median([a for a, _ in v])), 3),
                                   "p99_ms": w["worst_5s_p99_ms"]})
        out.append(w)
    return out


class RoundTrips:
    """Every round trip the master measured, read back from a recording: a state's echo of a
    command (its send stamp t1, its arrival at the slave t2, the state's send stamp t3) and the
    reaction the master computed from that state (its arrival t4): (t4 − t1) − (t3 − t2), as
    ``common.latency`` takes it, every stamp on the one host's monotonic clock."""

    KEEP = 2000  # states waiting for their reaction; older ones were never used (superseded)

    def __init__(self) -> None:
        from array import array

        self.arrival_ns = array("q")
        self.rtt_ms = array("d")
        self._states: dict[int, tuple[str, int, int, int]] = {}

    def on_state(self, d: dict) -> None:
        if d["cmd_seq"] >= 0 and d["cmd_stamp_ns"] > 0:
            self._states[d["seq"]] = (d["cmd_master"], d["cmd_stamp_ns"], d["cmd_rx_ns"], d["stamp_ns"])
            while len(self._states) > self.KEEP:
                del self._states[next(iter(self._states))]

    def on_reaction(self, d: dict) -> None:
        s = self._states.pop(d["state_seq"], None)
        if s is not None and s[0] == d["master"]:
            _, t1, t2, t3 = s
            self.arrival_ns.append(d["state_rx_ns"])
            self.rtt_ms.append(((d["state_rx_ns"] - t1) - (t3 - t2)) * 1e-6)


def read_states(path: Path, topic: str, round_trips: RoundTrips | None = None,
                reaction_topic: str | None = None) -> tuple[set[int], bool]:
    """The state seqs in one MCAP file, read front to back as any reader would, and whether the file
    is complete (a recorder killed mid-file leaves it without its summary: what it holds still reads).
    With ``round_trips``, the states and the master's reactions (``reaction_topic``) feed it."""
    from mcap.exceptions import McapError
    from mcap.reader import NonSeekingReader

    seqs: set[int] = set()
    topics = [topic] if round_trips is None else [topic, reaction_topic]
    with open(path, "rb") as fh:
        try:
            for _schema, channel, message in NonSeekingReader(fh).iter_messages(topics=topics):
                d = json.loads(message.data)
                if channel.topic == topic:
                    seqs.add(d["seq"])
                    if round_trips is not None:
                        round_trips.on_state(d)
                else:
                    round_trips.on_reaction(d)
        except (McapError, EOFError, ValueError):
            return seqs, False
    return seqs, True


def gap_runs(missing: list[int]) -> list[list[int]]:
    """Sorted missing seqs as [first, last] runs: [3, 4, 5, 9] → [[3, 5], [9, 9]]."""
    runs: list[list[int]] = []
    for seq in missing:
        if runs and seq == runs[-1][1] + 1:
            runs[-1][1] = seq
        else:
            runs.append([seq, seq])
    return runs


def recording(paths: list[Path], published: int, topic: str, recorder_died: bool = False,
              round_trips: RoundTrips | None = None, reaction_topic: str | None = None) -> dict:
    """The states in the recording's files against the seqs the slave sent while the recorder
    listened: from the first it recorded (the states before its subscription reached the slave,
    in the first tenths of a second, are counted apart) to the last the slave published, or, when
    the recorder was killed, to the last it recorded (the rest are counted apart)."""
    seqs: set[int] = set()
    complete = []
    for path in paths:
        got, whole = read_states(path, topic, round_trips, reaction_topic)
        seqs |= got
        complete.append(whole)
    first = min(seqs, default=published + 1)
    last = max(seqs, default=0) if recorder_died else published
    missing = sorted(set(range(first, last + 1)) - seqs)
    gaps = gap_runs(missing)
    return {"states_published": published, "before_the_recorder_listened": first - 1,
            "after_the_recorder_died": published - last,
            "states_recorded": len(seqs & set(range(first, last + 1))),
            "missing_states": len(missing), "gaps": gaps[:100], "files": [p.name for p in paths],
            "files_complete": complete, "size_bytes": sum(p.stat().st_size for p in paths)}


def loops(samples: list[tuple[float, str, float, int]], killed_s: float | None) -> dict:
    """Per side, the loop period's p99 (largest report) and overruns per minute, before and after
    the recorder was killed (or over the whole soak)."""
    out = {}
    for side in sorted({x[1] for x in samples}):
        rows = [x for x in samples if x[1] == side]
        parts = {"whole": rows} if killed_s is None else {
            "before_kill": [x for x in rows if x[0] < killed_s], "after_kill": [x for x in rows if x[0] >= killed_s + 1.0]}
        out[side] = {}
        for name, r in parts.items():
            span_min = (r[-1][0] - r[0][0]) / 60.0 if len(r) > 1 else 0.0
            out[side][name] = {"period_p99_ms": round(max(x[2] for x in r), 3) if r else None,
                               "overruns_per_min": round((r[-1][3] - r[0][3]) / span_min, 2) if span_min else None}
    return out


def _fd_growth(fds: list[int]) -> int:
    """The most open file descriptors after warm-up above the count at its end (0: flat or fewer)."""
    return max(0, max(fds) - fds[0]) if fds else 0


def summarise(raw: dict, out: Path, topic: str, reaction_topic: str) -> dict:
    cfg = raw["config"]
    procs = {}
    for name, samples in raw["samples"].items():
        procs[name] = {
            "rss_mb_first": round(samples[0].rss_bytes / 1e6, 2) if samples else None,
            "rss_mb_last": round(samples[-1].rss_bytes / 1e6, 2) if samples else None,
            "rss_growth_mb_per_h": round(growth_per_hour(samples, cfg.warmup_s) / 1e6, 3),
            "fds_first": samples[0].open_fds if samples else None,
            "fds_last": samples[-1].open_fds if samples else None,
            "fds_growth_after_warmup": _fd_growth([s.open_fds for s in samples if s.t_s >= cfg.warmup_s]),
            "cpu_pct": round(cpu_percent(samples), 1),
            "samples": [[round(s.t_s, 1), s.rss_bytes, s.open_fds, round(s.cpu_s, 2)] for s in samples]}
    sim_log = (out / "sim.log").read_text(errors="replace") if (out / "sim.log").exists() else ""
    t = trips(raw["events"], raw["injections"], raw["end_s"], drivers_neutral(sim_log, raw["t0_monotonic_s"]))
    slave_stats = out / "slave-stats.json"
    published = json.loads(slave_stats.read_text()).get("states_published", 0) if slave_stats.exists() else 0
    round_trips = RoundTrips()
    rec = recording(sorted(out.glob("run-*.mcap")) or [out / "run.mcap"], max(published, raw["last_seq"]), topic,
                    raw.get("recorder_killed_s") is not None, round_trips, reaction_topic)
    window_s = min(cfg.window_s, max(raw["end_s"] / 3.0, 1.0))
    windows = rtt_windows(raw["rtt"], window_s, raw["injections"], recorded=round_trips, t0_s=raw["t0_monotonic_s"])
    for w in windows:  # what the host did meanwhile
        stalls = [ms for t, ms in raw.get("host_stalls", []) if w["from_s"] <= t < w["from_s"] + window_s]
        w.update(host_stalls=len(stalls), worst_host_stall_ms=round(max(stalls, default=0.0), 1))
    lost = next((t for t, alive in raw.get("recorder", []) if not alive), None)
    first_p99 = windows[0]["p99_ms"] if windows else float("nan")
    summary = {
        "unrecovered_trips": sum(not x["recovered"] and not x["at_end"] for x in t),
        "unlatched_trips": sum(not x["latched"] for x in t),
        "missing_states": rec["missing_states"],
        "duration_s": round(raw["end_s"], 1), "chaos": cfg.chaos, "seed": cfg.seed,
        "t0_monotonic_s": raw["t0_monotonic_s"], "window_s": window_s,
        "config": asdict(cfg), "processes": procs, "trips": t,
        "injections": [asdict(i) for i in raw["injections"]],
        "injections_without_trip": sum(1 for i in raw["injections"]
                                       if not any(x["injected"] == i.kind and abs(x["t_s"] - i.t_s) <= NEUTRAL_WITHIN_S
                                                  for x in t)),
        "memory_growth_judged": raw["end_s"] - cfg.warmup_s >= GROWTH_JUDGED_AFTER_S,
        "rtt_windows": windows,
        "rtt_reports": [[round(t, 2), p50, p99] for t, p50, p99 in raw["rtt"]],
        "host_stalls": [[round(t, 3), ms] for t, ms in raw.get("host_stalls", [])],
        "rtt_p99_worst_over_first": round(max(w["p99_ms"] for w in windows) / first_p99, 3) if windows else None,
        "recording": rec, "states_seen_by_the_soak": raw["states_seen"], "returncodes": raw["returncodes"],
        "loops": loops(raw.get("loops", []), raw.get("recorder_killed_s")),
        "recorder_killed_s": raw.get("recorder_killed_s"),
        "recorder_alarm_s": lost,  # when the soak saw the recorder's liveliness token go
    }
    (out / "soak.json").write_text(json.dumps(summary, indent=1) + "\n")
    _markdown(out, summary)
    return summary


def _markdown(out: Path, s: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for name, p in s["processes"].items():
        if not p["samples"]:
            continue
        t = np.array([x[0] for x in p["samples"]]) / 60.0
        axes[0].plot(t, [x[1] / 1e6 for x in p["samples"]], label=name)
        axes[1].plot(t, [x[2] for x in p["samples"]], label=name)
    w = s["rtt_windows"]
    axes[2].plot([x["from_s"] / 60.0 for x in w], [x["p99_ms"] for x in w], "o-", label="p99")
    axes[2].plot([x["from_s"] / 60.0 for x in w], [x.get("worst_5s_p99_ms", x["p99_ms"]) for x in w], "x:",
                 label="largest 5 s p99")
    axes[2].plot([x["from_s"] / 60.0 for x in w], [x["p50_ms"] for x in w], "o-", label="p50")
    for ax, title in zip(axes, ("resident memory [MB]", "open file descriptors", "master's RTT per window [ms]")):
        ax.set_title(title)
        ax.set_xlabel("time [min]")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "soak.png", dpi=90)
    plt.close(fig)

    lines = [f"# Soak: {s['duration_s'] / 60:.1f} min{', with chaos' if s['chaos'] else ''}", "",
             f"unrecovered trips **{s['unrecovered_trips']}**, unlatched trips **{s['unlatched_trips']}**, "
             f"states missing from the recording **{s['missing_states']}** (of {s['recording']['states_published']}"
             f" published while the recorder listened; {s['recording']['before_the_recorder_listened']} before its "
             f"subscription reached the slave; recording {s['recording']['size_bytes'] / 1e6:.1f} MB).", "",
             "Memory growth is the least-squares slope after the warm-up ("
             + ("judged against 2 MB/h)." if s["memory_growth_judged"] else
                "shown, not judged: under 30 min after warm-up it is the allocators' settling, not a rate).") , "",
             "| process | RSS first → last (MB) | growth after warm-up (MB/h) | open fds first → last | CPU (% of a core) |",
             "|---|---:|---:|---:|---:|"]
    for name, p in s["processes"].items():
        lines.append(f"| {name} | {p['rss_mb_first']} → {p['rss_mb_last']} | {p['rss_growth_mb_per_h']:+.2f} | "
                     f"{p['fds_first']} → {p['fds_last']} | {p['cpu_pct']} |")
    lines += ["", "The master's round trip per window: p50 and p99 of every round trip it measured, read back "
              "from the recording (its states and the reactions computed from them), those from an injected "
              "fault to 2 s after it was restored left out; beside, the largest p99 of the master's own 5 s "
              "reports (without a recording, p50 and p99 come from the reports).", "",
              "| window from (min) | RTT p50 (ms) | p99 (ms) | round trips (left out) | largest 5 s p99 (ms) | "
              "reports (left out) | host stalls ≥ 5 ms (worst, ms) |", "|---:|---:|---:|---:|---:|---:|---:|"]
    lines += [f"| {w['from_s'] / 60:.1f} | {w['p50_ms']} | {w['p99_ms']} | "
              + (f"{w['round_trips']} ({w['round_trips_left_out']})" if "round_trips" in w else "–")
              + f" | {w.get('worst_5s_p99_ms', w['p99_ms'])} | {w['reports']} ({w['left_out']}) | "
              + (f"{w['host_stalls']} ({w['worst_host_stall_ms']})" if "host_stalls" in w else "–") + " |"
              for w in s["rtt_windows"]]
    lines += ["", f"{len(s['trips'])} trip(s); {len(s['injections'])} fault(s) injected, "
              f"{s['injections_without_trip']} of them without a trip.", "",
              "| t (s) | cause | injected | to neutral (ms) | latched | recovered after (s) |",
              "|---:|---|---|---:|---|---:|"]
    for x in s["trips"]:
        ms = "" if x["to_neutral_ms"] is None else x["to_neutral_ms"]
        rec = x["recovered_after_s"] if x["recovered_after_s"] is not None else ("(at the end)" if x["at_end"] else "no")
        lines.append(f"| {x['t_s']} | {x['cause']} | {x['injected'] or ''} | {ms} | {x['latched']} | {rec} |")
    lines += ["", "| loop | part | period p99 (ms) | overruns per minute |", "|---|---|---:|---:|"]
    for side, parts in s["loops"].items():
        lines += [f"| {side} | {name} | {v['period_p99_ms']} | {v['overruns_per_min']} |" for name, v in parts.items()]
    if s["recorder_killed_s"] is not None:
        rec = s["recording"]
        lines += ["", f"The recorder was killed (SIGKILL) at {s['recorder_killed_s']:.1f} s; the soak saw its "
                  f"liveliness token go at {s['recorder_alarm_s'] if s['recorder_alarm_s'] is None else round(s['recorder_alarm_s'], 1)} s. "
                  f"Files: " + ", ".join(f"{n} ({'complete' if c else 'cut short, read up to the cut'})"
                                         for n, c in zip(rec["files"], rec["files_complete"]))
                  + f"; {rec['after_the_recorder_died']} states published after it died."]
    gaps = s["recording"]["gaps"]
    lines += ["", "Gaps in the recording (state seqs): " + (", ".join(f"{a}–{b}" for a, b in gaps) if gaps else "none"),
              "", "![soak](soak.png)", ""]
    (out / "soak.md").write_text("\n".join(lines))


GROWTH_JUDGED_AFTER_S = 1800.0  # shorter, a slope of the allocators' warm-up is no hourly rate


def checks_failed(s: dict, max_growth_mb_per_h: float = 2.0, max_rtt_ratio: float = 1.5) -> list[str]:
    """The bounds on a soak's summary; empty when all hold. Memory growth is judged on runs with
    at least 30 min after warm-up (``memory_growth_judged`` says whether it was)."""
    bad = []
    for key in ("unrecovered_trips", "unlatched_trips", "missing_states"):
        if s[key]:
            bad.append(f"{key} {s[key]}")
    for name, p in s["processes"].items():
        if s.get("memory_growth_judged") and p["rss_growth_mb_per_h"] > max_growth_mb_per_h:
            bad.append(f"{name}: memory grows {p['rss_growth_mb_per_h']:.2f} MB/h")
        if p["fds_growth_after_warmup"] > 2:  # (fewer is no leak: a peer that went closed its sockets)
            bad.append(f"{name}: {p['fds_growth_after_warmup']} more open file descriptors after warm-up")
    ratio = s["rtt_p99_worst_over_first"]
    if ratio is not None and not (isinstance(ratio, float) and math.isnan(ratio)) and ratio > max_rtt_ratio:
        bad.append(f"RTT p99 per window up to {ratio}× the first window's")
    return bad


def reread(out: Path, topic: str, reaction_topic: str, event_topic: str) -> dict:
    """A soak directory's RTT windows recomputed from its recording: every round trip the master
    measured, for a soak.json written by a version that judged the largest 5 s p99 of a window.
    A soak.json without the soak's clock origin gets it from the slave's events in the recording,
    matched to its trips; one without the master's reports keeps each window's report counts
    and its largest reported p99."""
    from types import SimpleNamespace

    path = out / "soak.json"
    s = json.loads(path.read_text())
    files = sorted(out.glob("run-*.mcap")) or [out / "run.mcap"]
    injections = [SimpleNamespace(**i) for i in s["injections"]]
    t0_s = s.get("t0_monotonic_s")
    if t0_s is None:
        t0_s = _t0_from_events(files, event_topic, [x["t_s"] for x in s["trips"]])
    round_trips = RoundTrips()
    for p in files:
        read_states(p, topic, round_trips, reaction_topic)
    window_s = s.get("window_s") or min(s["config"]["window_s"], max(s["duration_s"] / 3.0, 1.0))
    if "rtt_reports" in s:
        windows = rtt_windows([tuple(r) for r in s["rtt_reports"]], window_s, injections, recorded=round_trips,
                              t0_s=t0_s)
    else:  # the reports were not kept: each window keeps its report counts and largest reported p99
        pooled = recorded_windows(round_trips, t0_s, window_s, injections)
        windows = []
        for old in s["rtt_windows"]:
            k = int(round(old["from_s"] / window_s))
            w = {"from_s": old["from_s"], "reports": old["reports"], "left_out": old["left_out"],
                 "worst_5s_p99_ms": old.get("worst_5s_p99_ms", old["p99_ms"])}
            w.update(pooled.get(k) or {"source": "reports", "p50_ms": old["p50_ms"], "p99_ms": w["worst_5s_p99_ms"]})
            windows.append(w)
    s.update(t0_monotonic_s=t0_s, window_s=window_s, rtt_windows=windows,
             rtt_p99_worst_over_first=round(max(w["p99_ms"] for w in windows) / windows[0]["p99_ms"], 3))
    path.write_text(json.dumps(s, indent=1) + "\n")
    _markdown(out, s)
    return s


def _t0_from_events(files: list[Path], event_topic: str, trip_t_s: list[float]) -> float:
    """The soak clock's origin (monotonic s): the slave's recorded stop events against its trips."""
    from mcap.reader import NonSeekingReader

    stops = []
    for p in files:
        with open(p, "rb") as fh:
            for _schema, _channel, message in NonSeekingReader(fh).iter_messages(topics=[event_topic]):
                d = json.loads(message.data)
                if d["source"].startswith("slave/") and d["kind"] == "stopped":
                    stops.append(d["stamp_ns"] * 1e-9)
    if not stops or not trip_t_s:
        raise ValueError("no slave stops in the recording, or no trips in soak.json: the soak's clock is unknown")
    best = max((sum(any(abs(e - t0 - t) < 0.002 for e in stops) for t in trip_t_s), t0)
               for t0 in {e - trip_t_s[0] for e in stops[:50]})
    if best[0] < len(trip_t_s) * 0.9:
        raise ValueError(f"only {best[0]} of {len(trip_t_s)} trips match the recorded stops")
    return best[1]
