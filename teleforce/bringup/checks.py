"""``teleforce bringup``: the checklist from a new machine to one teleforce may drive.

Each step measures something on the machine through its profile's devices, says what it found
and passes or fails; the first failure stops the checklist with what to check. In order: the bus
is up and error-free; every device in the profile answers (its frames seen; a CANopen node's
heartbeat, and OPERATIONAL once started); every sensor reads a plausible value at rest (stroke
within the cylinder's, pressures within range) and every valve driver follows its commands; each
axis jogged at a small opening and back to neutral, its stroke moving the way the command says
and both its pressures responding; each valve driver's own command timeout seen to act; then the
free grasping experiment per axis, f_pre fitted on the machine itself (``teleforce.bringup.f_pre``).

A jog whose stroke moves against the command is told apart by the force the pressures make
(a_c·Δp_cap − a_r·Δp_rod): if the valve pushed the way it was asked, the stroke sensor counts
backwards (the correction: the sensor's scale negated, its offset moved to the other end); if
the force went the other way too, the valve is plumbed reversed (its ``command_full`` negated).
The correction goes into the profile the checklist writes.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable

from common.axes import ARM, AXES, BOOM
from common.law_config import ControlLawConfig
from slave.core import PRESSURE_LIMIT_PA, STROKE_MARGIN_M, SlaveConfig
from slave.readings import SENSORS
from slave.profile import MachineProfile
from teleforce.bringup.f_pre import SweepFailed, calibrate_on_machine
from teleforce.bringup.link import NEUTRAL, MachineLink
from teleforce.experiments.calibrate_axes import SPEEDS

JOG_OPENING = 0.15  # the spool opening of a jog: slow, whatever the valve
JOG_S = 1.0  # at most: a jog stops once the piston has moved 2 cm
MOVED_M = 0.002  # a jog must move the piston this far
PRESSURE_RESPONSE_PA = 0.05e6  # and change each chamber's pressure this much
STILL_M = 0.001  # after the release: moved less than this in 0.2 s


@dataclass
class Step:
    name: str
    prompt: str  # what the technician is asked to do or confirm
    passed: bool = False
    measured: dict = field(default_factory=dict)
    check: str = ""  # what to check when it failed


@dataclass
class Outcome:
    steps: list[Step] = field(default_factory=list)
    profile: MachineProfile | None = None  # the profile with the corrections found
    corrections: list[str] = field(default_factory=list)
    law: ControlLawConfig | None = None  # the master's law with the thresholds fitted on the machine
    calibrated: list[str] = field(default_factory=list)  # the axes whose f_pre was fitted

    @property
    def passed(self) -> bool:
        return bool(self.steps) and all(s.passed for s in self.steps)


def run_checklist(link: MachineLink, profile: MachineProfile, confirm: Callable[[Step], bool],
                  report: Callable[[Step], None] = lambda s: None, law: ControlLawConfig | None = None,
                  f_pre_axes: tuple[int, ...] = tuple(range(len(AXES))), speeds=SPEEDS) -> Outcome:
    """The steps in order, each confirmed first (``confirm`` False: the technician stopped), until
    the first that fails. ``law``: the master's, whose thresholds the f_pre steps of ``f_pre_axes``
    fit at the stick commands ``speeds``."""
    cylinders = SlaveConfig().cylinders
    out = Outcome(profile=profile, law=law or ControlLawConfig())
    steps = [("bus", "The bus is up: listen for 1 s", lambda s: _bus(link, s)),
             ("devices", "Every device answers: 2 s, the machine at rest", lambda s: _devices(link, profile, s)),
             ("sensors", "Every sensor reads a plausible value at rest", lambda s: _sensors(link, cylinders, s))]
    for axis, name in enumerate(AXES):
        steps.append((f"jog {name}", f"Jog the {name}: a small opening for {JOG_S} s and back, the "
                      "machine clear around it (hold the enable: answer y)",
                      lambda s, axis=axis: _jog(link, out, axis, cylinders[axis], s)))
    steps.append(("driver timeouts", "Each valve driver's own command timeout: commands stop for 0.3 s",
                  lambda s: _timeouts(link, profile, s)))
    for axis in f_pre_axes:
        steps.append((f"f_pre {AXES[axis]}", f"Free grasping experiment, the {AXES[axis]}: swept at {len(speeds)} "
                      "speeds each way through the velocity servo, nothing within its reach (hold the enable: answer y)",
                      lambda s, axis=axis: _f_pre(link, out, axis, speeds, s)))
    for name, prompt, run in steps:
        step = Step(name, prompt)
        out.steps.append(step)
        if not confirm(step):
            step.check = "stopped by the technician"
            report(step)
            break
        run(step)
        report(step)
        if not step.passed:
            break
    return out


def _bus(link: MachineLink, step: Step) -> None:
    link.run(1.0)
    frames, errors = sum(link.frames_seen.values()), link.port.error_frames
    step.measured = {"frames_in_1_s": frames, "error_frames": errors, "interface": link.port.cfg.interface,
                     "channel": link.port.cfg.channel, "bitrate_bps": link.port.cfg.bitrate}
    step.passed = frames > 0 and errors == 0
    if not step.passed:
        step.check = ("no frame in 1 s: is the bus up at the profile's bit rate (`ip -details link show "
                      f"{link.port.cfg.channel}`), terminated at both ends, the devices powered?" if not frames else
                      f"{errors} error frames: bit rate, termination (120 Ω at each end), wiring")


def _devices(link: MachineLink, profile: MachineProfile, step: Step) -> None:
    link.run(2.0)
    names = link.devices.names
    if profile.canopen is not None:
        missing = sorted({names.get(r.axis, str(r.axis)) + f" ({r.value})" for r in link.faults})
        step.measured = {"nodes": len(profile.canopen.nodes), "not_answering": missing}
        step.check = "not heard, or not OPERATIONAL: its power, its node id, its bit rate" if missing else ""
    else:
        known = link.devices.message_names()
        inputs = {fid for fid in link.devices.inputs}
        missing = sorted(known[fid] for fid in inputs if not link.frames_seen.get(fid))
        step.measured = {"messages": len(inputs), "not_seen": missing}
        step.check = "never seen: the device's power, its wiring, its source address or frame id" if missing else ""
    step.passed = not missing


def _sensors(link: MachineLink, cylinders, step: Step) -> None:
    link.run(0.3)
    bad, values = [], {}
    for axis, name in enumerate(AXES):
        stroke = link.value("stroke", axis)
        values[name] = {k: link.value(k, axis) for k in (*SENSORS, "status")}
        if not isinstance(stroke, float) or not -STROKE_MARGIN_M <= stroke <= cylinders[axis].stroke_m + STROKE_MARGIN_M:
            bad.append(f"{name} stroke {stroke} outside [0, {cylinders[axis].stroke_m:.3f}] m")
        for kind in ("p_cap", "p_rod"):
            p = link.value(kind, axis)
            if not isinstance(p, float) or not 0.0 <= p < PRESSURE_LIMIT_PA:
                bad.append(f"{name} {kind} {p} outside [0, {PRESSURE_LIMIT_PA / 1e6:.0f}) MPa")
        if link.value("status", axis) != "active":
            bad.append(f"{name} valve driver {link.value('status', axis)}, not following its commands")
    step.measured = {"at_rest": values, "implausible": bad}
    step.passed = not bad
    step.check = "; ".join(bad) + ": the sensor's scaling in the profile, its wiring, its supply" if bad else ""


def _jog(link: MachineLink, out: Outcome, axis: int, cylinder, step: Step) -> None:
    name = AXES[axis]
    y0 = link.mean("stroke", axis)
    pc0, pr0 = link.mean("p_cap", axis), link.mean("p_rod", axis)
    sign = 1.0 if y0 is None or y0 < 0.5 * cylinder.stroke_m else -1.0  # towards mid-stroke
    spools = list(NEUTRAL)
    spools[axis] = sign * JOG_OPENING
    peak = {"p_cap": 0.0, "p_rod": 0.0}

    def watch() -> bool:
        for kind, rest in (("p_cap", pc0), ("p_rod", pr0)):
            p = link.value(kind, axis)
            if isinstance(p, float) and rest is not None and abs(p - rest) > abs(peak[kind]):
                peak[kind] = p - rest
        y = link.value("stroke", axis)
        return isinstance(y, float) and abs(y - y0) > 0.02  # 2 cm: enough, whatever the valve's speed

    link.run(JOG_S, spools, until=watch)
    y1 = link.value("stroke", axis)
    link.run(0.3)  # released: neutral
    y2 = link.mean("stroke", axis)
    moved = (y1 - y0) if isinstance(y1, float) and y0 is not None else 0.0
    after = (y2 - y1) if isinstance(y1, float) and y2 is not None else 0.0
    force = cylinder.driving_force_n(peak["p_cap"], peak["p_rod"])  # the pressures' push, from rest
    step.measured = {"command": sign * JOG_OPENING, "moved_m": round(moved, 5), "after_release_m": round(after, 5),
                     "dp_cap_pa": round(peak["p_cap"]), "dp_rod_pa": round(peak["p_rod"]), "force_n": round(force)}
    if abs(moved) < MOVED_M:
        step.check = (f"the {name} moved {moved * 1e3:.1f} mm: the valve driver's wiring and supply, the pump, "
                      "the profile's command signal for this axis")
    elif moved * sign < 0:
        if force * sign > 0:
            io = out.profile.axes[axis]
            fixed = replace(io, stroke_m_per_unit=-io.stroke_m_per_unit,
                            stroke_offset_m=cylinder.stroke_m - io.stroke_offset_m)
            what = f"{name}: the stroke sensor counts backwards (stroke_m_per_unit negated, stroke_offset_m " \
                   f"{fixed.stroke_offset_m:.4f})"
        else:
            io = out.profile.axes[axis]
            fixed = replace(io, command_full=-io.command_full)
            what = f"{name}: the valve is plumbed reversed (command_full negated)"
        out.profile = replace(out.profile, **{name: fixed})
        out.corrections.append(what)
        step.check = (f"the {name} moved {moved * 1e3:.1f} mm against the command: {what}; the corrected "
                      "profile is written, run the bring-up again with it")
    elif min(abs(peak["p_cap"]), abs(peak["p_rod"])) < PRESSURE_RESPONSE_PA:
        step.check = (f"a pressure did not respond (cap {peak['p_cap'] / 1e6:+.2f}, rod {peak['p_rod'] / 1e6:+.2f} MPa): "
                      "that transmitter's wiring, its scaling in the profile, which chamber it is on")
    elif abs(after) > STILL_M:
        step.check = f"the {name} moved on {after * 1e3:.1f} mm after the release: the valve does not centre"
    else:
        step.passed = True
    if step.passed:  # back where it was
        back = list(NEUTRAL)
        back[axis] = -sign * JOG_OPENING
        link.run(JOG_S, back, until=lambda: isinstance(link.value("stroke", axis), float)
                 and (link.value("stroke", axis) - y0) * sign <= 0.0)
        link.run(0.2)


def _timeouts(link: MachineLink, profile: MachineProfile, step: Step) -> None:
    limit_s = link.devices.driver_timeout_s + 0.03  # + a status frame's period and a cycle or two
    link.run(0.2)
    stopped_at = link.t_s
    neutral_after: dict[str, float] = {}

    def watch() -> bool:
        for axis, name in enumerate(AXES):
            if name not in neutral_after and link.value("status", axis) not in ("active", None):
                neutral_after[name] = link.t_s - stopped_at
        return len(neutral_after) == len(AXES)

    link.run(0.3, send=False, until=watch)
    link.run(0.3)  # commands again: the drivers follow again
    late = {n: t for n, t in neutral_after.items() if t > limit_s}
    never = [n for n in AXES if n not in neutral_after]
    step.measured = {"neutral_after_ms": {n: round(t * 1e3, 1) for n, t in neutral_after.items()},
                     "limit_ms": round(limit_s * 1e3, 1),
                     "following_again": all(link.value("status", a) == "active" for a in range(len(AXES)))}
    step.passed = not late and not never and step.measured["following_again"]
    if not step.passed:
        step.check = (f"never neutral: {', '.join(never)}; " if never else "") + \
            (f"late: {late}; " if late else "") + "the valve driver's command timeout (its own configuration)"


def _f_pre(link: MachineLink, out: Outcome, axis: int, speeds, step: Step) -> None:
    name = AXES[axis]
    try:
        result = calibrate_on_machine(link, axis, out.law, speeds)
    except (SweepFailed, ValueError) as exc:
        link.run(0.3)
        step.check = f"{exc}: the {name} must move freely over the middle of its stroke, nothing in its reach"
        return
    out.law = result.law
    out.calibrated.append(name)
    step.measured = {"samples": result.samples, "cycles": result.cycles, "rms_residual_n": round(result.rms_residual_n),
                     "fitted_n": {"expand": _rounded(result.fitted.expand_n), "contract": _rounded(result.fitted.contract_n)},
                     "f_pre_n": {"expand": _rounded(result.curve.expand_n), "contract": _rounded(result.curve.contract_n)},
                     "trips_per_offset_step": list(result.trips_per_iteration)}
    if axis in (BOOM, ARM):  # gravity's mass moments, fitted with the threshold
        fitted = result.law.axis_law(axis)
        step.measured["q_kgm"] = {"boom": round(fitted.q_boom_kgm, 1), "arm": round(fitted.q_arm_kgm, 1)}
    step.passed = True


def _rounded(c: tuple[float, float, float]) -> list[float]:
    return [round(x, 1) for x in c]
