"""Output-error identification from a machine's recording (``teleforce record``, a demo's run.mcap).

The recording's states carry, per cycle, the valve commands the slave sent and what the sensors
measured: the glove's stroke y_s, its driving force f_s = a_c·p_c − a_r·p_r, the finger distance.
The replay cuts the run into segments of ``SEGMENT_S``; each starts the simulated machine at the
measured stroke and velocity, plays the recorded valve commands into it at the recorded times,
and compares the simulated stroke and driving force with the measured ones at every state.
Short segments keep a small parameter error from integrating into a large stroke drift (the
multiple-shooting idea), so the residual measures the model, not the drift. The object between
the forks is the one the run asked for (its ``sim/object`` requests), placed, as the simulated
machine places it, once the glove is open wider than the object.

Residuals are (simulated − measured) / scale, with ``STROKE_SCALE_M`` and ``FORCE_SCALE_N``
weighting the two channels alike.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from common.axes import GLOVE
from common.config import ConfigError
from common.keys import Keys
from slave.sim import hydraulics as hy
from slave.sim.machine import SimulatedMachine
from slave.sim.plant import MachineConfig

SEGMENT_S = 1.0
STROKE_SCALE_M = 0.5e-3
FORCE_SCALE_N = 100.0
NEEDED = ("stamp_ns", "y_s_m", "ydot_s_mps", "f_s_n", "d_m", "spool", "safety")


@dataclass(frozen=True)
class Recording:
    """The glove's channels at each state, in the slave's time (s), and the objects asked for."""

    source: str
    t_s: np.ndarray
    y_m: np.ndarray
    ydot_mps: np.ndarray
    f_s_n: np.ndarray
    spool: np.ndarray
    running: np.ndarray
    wanted: list[str]  # the object the run asked for at each state ("" none)

    def segments(self) -> list[tuple[int, int]]:
        """[start, end) index ranges of about SEGMENT_S each, over running stretches."""
        out, start = [], None
        for k in range(len(self.t_s)):
            if not self.running[k]:
                if start is not None and k - start > 2:
                    out.append((start, k))
                start = None
                continue
            if start is None:
                start = k
            elif self.t_s[k] - self.t_s[start] >= SEGMENT_S:
                out.append((start, k + 1))
                start = k
        if start is not None and len(self.t_s) - start > 2:
            out.append((start, len(self.t_s)))
        return out


def load_recording(path: Path, keys: Keys | None = None) -> Recording:
    """The states and object requests of an MCAP recording (ConfigError naming what is missing)."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    keys = keys or Keys()
    states, requests = [], []
    try:
        with open(path, "rb") as fh:
            for _schema, channel, message in make_reader(fh).iter_messages():
                if channel.topic == keys.state:
                    states.append((message.log_time, json.loads(message.data)))
                elif channel.topic == keys.sim_object:
                    requests.append((message.log_time, json.loads(message.data).get("object", "")))
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such recording") from None
    except (McapError, ValueError, OSError) as exc:
        raise ConfigError(f"{path}: not a readable MCAP recording ({exc})") from None
    if not states:
        raise ConfigError(f"{path}: no states on channel {keys.state} (record the machine's traffic with "
                          "`teleforce record`)")
    missing = [c for c in NEEDED if c not in states[0][1]]
    if missing:
        raise ConfigError(f"{path}: the states on {keys.state} lack channel(s) {', '.join(missing)}")
    states.sort(key=lambda s: s[1]["stamp_ns"])
    requests.sort()
    wanted, current, j = [], "", 0
    for log_time, _ in states:
        while j < len(requests) and requests[j][0] <= log_time:
            current = requests[j][1]
            j += 1
        wanted.append(current)
    col = lambda name: np.array([s[name][GLOVE] for _, s in states], dtype=float)  # noqa: E731
    return Recording(str(path), np.array([s["stamp_ns"] for _, s in states], dtype=float) * 1e-9,
                     col("y_s_m"), col("ydot_s_mps"), col("f_s_n"), col("spool"),
                     np.array([s["safety"] == "running" for _, s in states]), wanted)


def replay(plant: MachineConfig, rec: Recording) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(indices compared, simulated stroke, simulated f_s) over every segment."""
    objects = plant.objects()
    idx, ys, fs = [], [], []
    for a, b in rec.segments():
        machine = SimulatedMachine(plant, seed=0)
        s = machine.states[GLOVE]
        machine.states[GLOVE] = hy.CylinderState(float(rec.y_m[a]), float(rec.ydot_mps[a]), s.p_c_pa, s.p_r_pa)
        machine.spool_positions[GLOVE] = float(rec.spool[a])
        # The object already between the forks when the segment starts (it may hold them apart).
        machine.object = objects[rec.wanted[a]] if rec.wanted[a] else None
        for k in range(a, b - 1):
            name = rec.wanted[k]
            current = machine.object.name if machine.object is not None else ""
            if name != current and (not name or machine.finger_distance_m > objects[name].width_m):
                machine.place_object(objects[name] if name else None)
            machine.command([float(rec.spool[k]), 0.0, 0.0, 0.0])
            machine.advance(max(rec.t_s[k + 1] - rec.t_s[k], 1e-4))
            idx.append(k + 1)
            ys.append(machine.states[GLOVE].y_m)
            fs.append(machine.driving_force_n(GLOVE))
    return np.array(idx, dtype=int), np.array(ys), np.array(fs)


def residuals(plant: MachineConfig, recordings: list[Recording]) -> np.ndarray:
    out = []
    for rec in recordings:
        idx, ys, fs = replay(plant, rec)
        out.append((ys - rec.y_m[idx]) / STROKE_SCALE_M)
        out.append((fs - rec.f_s_n[idx]) / FORCE_SCALE_N)
    return np.concatenate(out)


@dataclass(frozen=True)
class RecordingObjective:
    """Residuals of the recordings for log factors x of the free parameters (picklable)."""

    recordings: tuple[Recording, ...]
    model: object  # params.Model
    free: tuple

    def __call__(self, x) -> np.ndarray:
        import math

        from teleforce.identify.params import apply

        try:
            m = apply(self.model, list(self.free), [math.exp(v) for v in x])
        except ConfigError:  # a combination the plant refuses: as bad as it gets, same length
            n = sum(2 * (b - a - 1) for r in self.recordings for a, b in r.segments())
            return np.full(n, 1e3)
        return residuals(m.plant, list(self.recordings))
