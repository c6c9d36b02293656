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


def rtt_windows(rtt: list[tuple[float, float, float]], window_s: float, injections=(),
                report_window_s: float = 5.0) -> list[dict]:
    """Per window of the soak: the master's reported RTT p50 (median of its reports) and p99 (the
    largest). Reports whose own 5 s window holds an injected fault or the restart after it are
    left out and counted: a frozen master measures its freeze, not the link."""
    windows: dict[int, list[tuple[float, float]]] = {}
    left_out: dict[int, int] = {}
    for t, p50, p99 in rtt:
        k = int(t // window_s)
        if any(i.t_s <= t <= i.restored_s + report_window_s + RESTART_S for i in injections):
            left_out[k] = left_out.get(k, 0) + 1
            continue
        windows.setdefault(k, []).append((p50, p99))
    return [{"from_s": k * window_s, "reports": len(v), "left_out": left_out.get(k, 0),
             "p50_ms": round(float(np.median([a for a, _ in v])), 3),
             "p99_ms": round(max(b for _, b in v), 3)} for k, v in sorted(windows.items())]


def read_states(path: Path, topic: str) -> tuple[set[int], bool]:
    """The state seqs in one MCAP file, read front to back as any reader would, and whether the file
    is complete (a recorder killed mid-file leaves it without its summary: what it holds still reads)."""
    from mcap.exceptions import McapError
    from mcap.reader import NonSeekingReader

    seqs: set[int] = set()
    with open(path, "rb") as fh:
        try:
            for _schema, channel, message in NonSeekingReader(fh).iter_messages(topics=[topic]):
                seqs.add(json.loads(message.data)["seq"])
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


def recording(paths: list[Path], published: int, topic: str, recorder_died: bool = False) -> dict:
    """The states in the recording's files against the seqs the slave sent while the recorder
    listened: from the first it recorded (the states before its subscription reached the slave,
    in the first tenths of a second, are counted apart) to the last the slave published, or, when
    the recorder was killed, to the last it recorded (the rest are counted apart)."""
    seqs: set[int] = set()
    complete = []
    for path in paths:
        got, whole = read_states(path, topic)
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


def summarise(raw: dict, out: Path, topic: str) -> dict:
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
    windows = rtt_windows(raw["rtt"], min(cfg.window_s, max(raw["end_s"] / 3.0, 1.0)), raw["injections"])
    slave_stats = out / "slave-stats.json"
    published = json.loads(slave_stats.read_text()).get("states_published", 0) if slave_stats.exists() else 0
    rec = recording(sorted(out.glob("run-*.mcap")) or [out / "run.mcap"], max(published, raw["last_seq"]), topic,
                    raw.get("recorder_killed_s") is not None)
    lost = next((t for t, alive in raw.get("recorder", []) if not alive), None)
    first_p99 = windows[0]["p99_ms"] if windows else float("nan")
    summary = {
        "unrecovered_trips": sum(not x["recovered"] and not x["at_end"] for x in t),
        "unlatched_trips": sum(not x["latched"] for x in t),
        "missing_states": rec["missing_states"],
        "duration_s": round(raw["end_s"], 1), "chaos": cfg.chaos, "seed": cfg.seed,
        "config": asdict(cfg), "processes": procs, "trips": t,
        "injections": [asdict(i) for i in raw["injections"]],
        "injections_without_trip": sum(1 for i in raw["injections"]
                                       if not any(x["injected"] == i.kind and abs(x["t_s"] - i.t_s) <= NEUTRAL_WITHIN_S
                                                  for x in t)),
        "memory_growth_judged": raw["end_s"] - cfg.warmup_s >= GROWTH_JUDGED_AFTER_S,
        "rtt_windows": windows,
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
             + ("judged against 2 MB/h." if s["memory_growth_judged"] else
                "shown, not judged: under 30 min after warm-up it is the allocators' settling, not a rate.") , "",
             "| process | RSS first → last (MB) | growth after warm-up (MB/h) | open fds first → last | CPU (% of a core) |",
             "|---|---:|---:|---:|---:|"]
    for name, p in s["processes"].items():
        lines.append(f"| {name} | {p['rss_mb_first']} → {p['rss_mb_last']} | {p['rss_growth_mb_per_h']:+.2f} | "
                     f"{p['fds_first']} → {p['fds_last']} | {p['cpu_pct']} |")
    lines += ["", "| window from (min) | master's RTT p50 (ms) | p99 (ms) | reports | left out (a fault in them) |",
              "|---:|---:|---:|---:|---:|"]
    lines += [f"| {w['from_s'] / 60:.1f} | {w['p50_ms']} | {w['p99_ms']} | {w['reports']} | {w['left_out']} |"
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
