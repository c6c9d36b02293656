"""``teleforce experiment latency``: sweeps of delay, jitter and loss, with a report.

Each condition (added round-trip delay × control × trial, at the given jitter and loss) runs the
paper's scenario with the operator's hand–stick model (``latency_sim``). Output: ``results.csv``
(one row per condition and trial), PNG plots and ``report.md`` embedding them.
"""

from __future__ import annotations

import csv
import math
import sys
import time
from pathlib import Path

import numpy as np

from common.law_config import ControlLawConfig
from common.link_timeout import LinkTimeoutConfig
from teleforce.experiments.latency_sim import Condition, run_condition
from teleforce.experiments.links import LinkModel
from teleforce.lab.profiles import load_profile, nominal

RESULT_COLUMNS = ("profile", "delay_ms", "jitter_ms", "loss_pct", "link", "control", "trial", "rtt_p50_ms", "rtt_p99_ms",
                  "link_rtt_p50_ms", "link_median_sum_ms",
                  "foam_compression_felt_m", "foam_felt_t_s", "foam_k_tm", "foam_peak_compression_m", "peak_torque",
                  "stepwise_steps", "stepwise_felt", "stepwise_rises", "oscillation_energy",
                  "passivity_min_j", "failsafe_trips", "trip_causes", "cmd_timeout_longest_ms", "playout_deepest_ms", "guard_holds", "tdpa_dissipated_j", "host_freezes", "completed",
                  "sim_time_s")
TRACE_DELAYS = 3  # T_r traces at this many delays (lowest, middle, highest)


def progress(done: int, total: int, label: str, started: float) -> None:
    width = 30
    filled = int(width * done / total)
    elapsed = time.monotonic() - started
    sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} {label:40} {elapsed:5.1f} s")
    sys.stderr.flush()
    if done == total:
        sys.stderr.write("\n")


def run_sweep(out: Path, delays_ms: list[float], controls: list[str], trials: int = 1, jitter_ms: float = 0.0,
              loss_pct: float = 0.0, law: ControlLawConfig | None = None, rtt_budget_ms: float = 250.0,
              show_progress: bool = True, plant=None, scenario=None, model: LinkModel | None = None,
              profiles: list[str] | None = None, cmd_timeout: LinkTimeoutConfig | None = None) -> list[dict]:
    """Every control and trial at each added delay, or (``profiles``) on each link profile."""
    law = law or ControlLawConfig()
    model = model or LinkModel()
    timeout = cmd_timeout or LinkTimeoutConfig()
    out.mkdir(parents=True, exist_ok=True)
    if profiles:
        links = []
        for name in profiles:
            label, schedule, description = load_profile(name)
            nom = nominal(schedule)
            links.append((dict(delay_ms=nom.delay_ms, jitter_ms=nom.jitter_ms, loss=nom.loss, profile=label,
                               schedule=schedule), f"{label}: {description}" if description else label))
        link_text = f"{model.describe().split(';')[0]}; the profiles: " + "; ".join(d for _, d in links)
    else:
        links = [(dict(delay_ms=d, jitter_ms=jitter_ms, loss=loss_pct / 100.0), "") for d in delays_ms]
        link_text = model.describe()
    conditions = [Condition(control, trial=trial, rtt_budget_ms=rtt_budget_ms, model=model, cmd_timeout=timeout,
                            **link) for link, _ in links for control in controls for trial in range(trials)]
    trace_delays = _trace_delays([c.delay_ms for c in conditions])
    results, traces = [], {}
    started = time.monotonic()
    for k, cond in enumerate(conditions):
        if show_progress:
            progress(k, len(conditions), f"{cond.control} {cond.profile or f'{cond.delay_ms:g} ms'} trial {cond.trial}",
                     started)
        r = run_condition(cond, law, keep_trace=True, plant=plant, scenario=scenario)
        trace = r.pop("trace")
        if cond.trial == 0:
            traces[(cond.control, cond.delay_ms)] = trace
        results.append(r)
    if show_progress:
        progress(len(conditions), len(conditions), "done", started)
    write_results(out / "results.csv", results)
    plots = _plots(out, results, traces, controls, trace_delays)
    _report(out, results, plots, controls, jitter_ms, loss_pct, trials, rtt_budget_ms, time.monotonic() - started,
            link=link_text, profiles=bool(profiles))
    return results


def _trace_delays(delays: list[float]) -> list[float]:
    ordered = sorted(set(delays))
    if len(ordered) <= TRACE_DELAYS:
        return ordered
    return [ordered[0], ordered[len(ordered) // 2], ordered[-1]]


def _mean(rows: list[dict], key: str) -> float:
    values = [r[key] for r in rows if key in r and r[key] != "" and not (isinstance(r[key], float) and math.isnan(r[key]))]
    return float(np.mean(values)) if values else float("nan")


def plot_against_delay(path: Path, results: list[dict], controls: list[str], right_key: str, right_label: str,
                       right_title: str, diagonal: bool = False) -> None:
    """Two panels against the added delay, a line per control: foam compression when felt, and
    ``right_key`` (``diagonal`` draws y = x on the right, for a measured delay)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    delays = sorted({r["delay_ms"] for r in results})
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    for control in controls:
        rows = [[r for r in results if r["control"] == control and r["delay_ms"] == d] for d in delays]
        ax1.plot(delays, [_mean(rs, "foam_compression_felt_m") * 100 for rs in rows], "o-", label=control)
        ax2.plot(delays, [_mean(rs, right_key) for rs in rows], "o-", label=control)
    if diagonal:
        ax2.plot(delays, delays, "k:", lw=0.8, label="added")
    ax1.set_title("How far the foam is crushed before it is felt")
    ax1.set_ylabel("foam compression when felt [cm]")
    ax2.set_title(right_title)
    ax2.set_ylabel(right_label)
    for ax in (ax1, ax2):
        ax.set_xlabel("added round-trip delay [ms]")
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_results(path: Path, results: list[dict]) -> None:
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=RESULT_COLUMNS)
        writer.writeheader()
        for r in results:
            writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def _plots(out: Path, results: list[dict], traces: dict, controls: list[str], trace_delays: list[float]) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = ["compression-vs-delay.png"]
    plot_against_delay(out / files[0], results, controls, "oscillation_energy", "stick oscillation power above 1.5 Hz",
                       "Stability measure (higher: more oscillation)")

    fig, ax = plt.subplots(figsize=(8, 4))
    for d in trace_delays:
        rtts = traces.get((controls[0], d), {}).get("rtt_ms", [])
        if rtts:
            ax.hist(rtts, bins=40, alpha=0.6, label=f"added {d:g} ms")
    ax.set_xlabel("measured round trip [ms]")
    ax.set_ylabel("states")
    ax.set_title(f"Measured RTT ({controls[0]} control)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "rtt-histograms.png", dpi=100)
    plt.close(fig)
    files.append("rtt-histograms.png")

    fig, axes = plt.subplots(len(trace_delays), 1, figsize=(11, 2.4 * len(trace_delays)), sharex=True, squeeze=False)
    for ax, d in zip(axes[:, 0], trace_delays):
        for control in controls:
            tr = traces.get((control, d))
            if tr:
                ax.plot(tr["t_s"], tr["T_r"], lw=0.8, label=control)
        ax.axhline(0.17, color="k", ls=":", lw=0.8)
        ax.set_ylabel(f"T_r\n+{d:g} ms")
        ax.set_ylim(-1.05, 1.05)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper left", fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle("Reaction torque T_r through the scenario at several delays (dotted: T_s)")
    fig.tight_layout()
    fig.savefig(out / "torque-traces.png", dpi=100)
    plt.close(fig)
    files.append("torque-traces.png")
    return files


def _report(out: Path, results: list[dict], plots: list[str], controls: list[str], jitter_ms: float,
            loss_pct: float, trials: int, rtt_budget_ms: float, wall_s: float,
            mode: str = "simulated time; the paper's scenario with the operator's hand–stick model",
            notes: tuple[str, ...] = (),
            link: str = "TCP through the relay (in order; jitter Gaussian, clipped at −2σ)",
            profiles: bool = False) -> None:
    keys = sorted({(r["delay_ms"], r.get("profile", "")) for r in results})
    network = ("the link profiles' schedules (delay: each profile's round trip between its events)" if profiles else
               f"added round-trip delay split evenly between the two directions; jitter σ {jitter_ms:g} ms per "
               f"direction; loss {loss_pct:g} % per message")
    lines = ["# Latency sweep", "",
             f"{mode[0].upper() + mode[1:]}; {network}; the link: {link}; {trials} trial(s) per condition; "
             f"the slave's RTT stop budget {rtt_budget_ms:g} ms. Swept in {wall_s:.1f} s of wall time.", "",
             f"| {'profile (round trip, ms)' if profiles else 'delay (ms)'} | control | RTT p50 / p99 (ms) | "
             "the link's RTT p50 (ms) | foam compression when felt (cm) | foam felt | foam k_tm | "
             "foam's deepest compression (cm) | stepwise squeeze: steps felt, rising | "
             "oscillation power | passivity min (J) | TDPA dissipated (J) | fail-safe trips | guard holds (cycles) | "
             "scenario completed |",
             "|---:|---|---:|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|---|"]
    for d, profile in keys:
        for control in controls:
            rs = [r for r in results if (r["delay_ms"], r.get("profile", "")) == (d, profile) and r["control"] == control]
            done = sum(bool(r["completed"]) for r in rs)
            lines.append(f"| {f'{profile} ({d:g})' if profile else f'{d:g}'} | {control} | "
                         f"{_mean(rs, 'rtt_p50_ms'):.1f} / {_mean(rs, 'rtt_p99_ms'):.1f} | "
                         f"{_mean(rs, 'link_rtt_p50_ms'):.1f} | "
                         f"{_mean(rs, 'foam_compression_felt_m') * 100:.1f} | "
                         f"{sum(not math.isnan(r['foam_compression_felt_m']) for r in rs)}/{len(rs)} | "
                         f"{_mean(rs, 'foam_k_tm'):.1f} | {_mean(rs, 'foam_peak_compression_m') * 100:.1f} | "
                         f"{_mean(rs, 'stepwise_felt'):.1f} of {_mean(rs, 'stepwise_steps'):.1f}, "
                         f"{_mean(rs, 'stepwise_rises'):.1f} | "
                         f"{_mean(rs, 'oscillation_energy'):.2e} | "
                         f"{_mean(rs, 'passivity_min_j'):.2f} | {_mean(rs, 'tdpa_dissipated_j'):.3f} | "
                         f"{sum(r['failsafe_trips'] for r in rs)} (at most {max(r['failsafe_trips'] for r in rs)} in a trial) | "
                         f"{sum(int(r.get('guard_holds') or 0) for r in rs)} | {done}/{len(rs)} |")
    lines += ["", "Means over the trials in which the foam was felt (foam felt: how many; a trial without it: "
              "above the RTT budget the slave's fail-safe keeps the machine stopped). The stepwise squeeze: per "
              "trial, its steps (a squeeze and the hold after it), those whose reaction was felt (peak T_r ≥ "
              "T_s), and those whose peak rose over the step before (or reached the motor's limit).", ""]
    for note in notes:
        lines += [note, ""]
    for p in plots:
        lines += [f"![{p}]({p})", ""]
    (out / "report.md").write_text("\n".join(lines) + "\n")
