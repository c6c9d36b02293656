"""The paper's grasping scenario as the operator plays it, and the record of when grasps were felt.

Scenario, as in the paper's Figs. 9 and 10: A, the stick moved in free space; B, the glove
closing on the first object; C1–C3, the concrete block, the tyre and the foam grasped slowly in
turn until the operator feels the reaction, then released (the next object is put between the
open forks); C4, a stepwise squeeze of the foam until the largest reaction is felt; D, release.

The operator knows the objects' sizes (they see them): the widths between the forks come from
the plant (``MachineConfig.objects``); ``PAPER_OBJECT_WIDTHS_M`` are the default plant's.

The scenario's parameters are the operator's, not the machine's: the stick level at which they
close on an object until they feel it (C1–C3) and squeeze in each step of C4. The paper says
only that every grasp was slow, and its two runs were sessions of their own (they did not even
place the objects alike), so each run has its stick: ``grasp_stick`` for the conventional run,
``improved_grasp_stick`` for the improved one (and the controls built on it). The defaults are
what the identification of the paper's machine from both runs found (``teleforce identify
--targets``, docs/identification/; the prior was 0.3 for both). ``--grasp-stick Y`` sets both,
for one operator under both controls.
"""

from __future__ import annotations

from dataclasses import dataclass

from common.classifier import ObjectClass
from common.config import bounded, check_bounds
from master.operator_sim import FreeMotion, GraspUntilFelt, Gesture, Hold, MoveTo, StepwiseSqueeze

PAPER_OBJECT_WIDTHS_M = {"concrete": 0.20, "tyre": 0.342, "foam": 0.16}
GRASPS = {"C1": "concrete", "C2": "tyre", "C3": "foam", "C4": "foam_stepwise"}
STICK_COLUMNS = ("t_s", "phase", "Y_m")  # the scripted stick at every command, for its oscillation
TIMELINE_COLUMNS = ("control", "object", "phase", "gesture", "t_s", "Y_m", "y_s_m", "ydot_s_mps", "f_s_n", "f_pre_n",
                    "T", "T_r", "k_tm", "d_m", "D", "object_class")
OPEN_D_M = 0.70  # open enough to swap objects
APPROACH_M = 0.04  # the stick slows to the grasp stick this far before the object


@dataclass(frozen=True, slots=True)
class ScenarioConfig:
    # the fit's values as found, unrounded: the paper's figures are a staircase in them, and six
    # digits already move the fit's cost from 1.11 to 1.27 (docs/paper.md)
    grasp_stick: float = bounded(0.34927584612151313, 0.05, 1.0)  # Y_m while grasping, the conventional run: identified
    improved_grasp_stick: float = bounded(0.16319960437159933, 0.05, 1.0)  # the same in the improved run: identified

    def __post_init__(self) -> None:
        check_bounds(self)

    @classmethod
    def one_operator(cls, stick: float) -> ScenarioConfig:
        """Both runs with the same stick: one operator under both controls."""
        return cls(grasp_stick=stick, improved_grasp_stick=stick)

    def stick(self, mode: str) -> float:
        """The grasp stick of the run under the law's ``mode`` (conventional, or improved and the
        controls built on it)."""
        return self.grasp_stick if mode == "conventional" else self.improved_grasp_stick


@dataclass(frozen=True, slots=True)
class Step:
    object: str | None  # what lies between the forks during this gesture
    gesture: Gesture


def paper_scenario(widths_m: dict[str, float] | None = None, cfg: ScenarioConfig | None = None,
                   mode: str = "improved", approach_m: float = APPROACH_M) -> list[Step]:
    """Object placements and the operator's gestures, phase by phase, for the run under ``mode``.

    ``approach_m``: how far before each of C1–C3's objects the operator slows to the grasp stick;
    an operator whose hand lags the intention (``master.arm_model``) slows earlier, so the glove
    still meets the object at the grasp's slow speed. In C4 the operator closes at the grasp stick
    until the forks touch the foam (as seen on the camera or in the virtual space), so every
    squeeze is on it: the first one too reaches Fig. 5's d_t and is felt."""
    widths = widths_m or PAPER_OBJECT_WIDTHS_M
    stick = (cfg or ScenarioConfig()).stick(mode)
    steps: list[Step] = [  # free motion about mid stroke, clear of the end stops
        Step(None, MoveTo("A", 0.6, 0.5, label="to mid stroke")),
        Step(None, FreeMotion("A")),
        Step(None, MoveTo("A", -0.6, OPEN_D_M, label="open")),
        Step(None, Hold("A", 0.5)),
    ]
    for phase, name in (("C1", "concrete"), ("C2", "tyre"), ("C3", "foam")):
        close_phase = "B" if phase == "C1" else phase
        steps += [
            Step(name, MoveTo(close_phase, 0.6, widths[name] + approach_m, label="close on the object")),
            Step(name, GraspUntilFelt(phase, y_m=stick)),
            Step(name, Hold(phase, 0.5)),
            Step(name, MoveTo(phase, -0.6, OPEN_D_M, label="release")),
            Step(name, Hold(phase, 0.3)),
        ]
    steps += [
        Step("foam", MoveTo("C4", 0.6, widths["foam"] + APPROACH_M, label="close on the object")),
        Step("foam", MoveTo("C4", stick, widths["foam"], label="touch the object")),
        Step("foam", StepwiseSqueeze("C4", y_m=stick)),
        Step("foam", MoveTo("D", -0.6, OPEN_D_M, label="release")),
        Step("foam", Hold("D", 0.5)),
    ]
    return steps


class GraspRecord:
    """When each grasp was first felt and how the classifier settled, from per-cycle samples.

    The class and k_tm reported are those of the grasp that was felt, as they stood when it
    ended (the classifier back to none); later contacts in the same phase, such as a brief
    reaction while opening the glove, do not overwrite them. A felt contact that ends still
    undetermined may be a free-motion reaction on the approach: a later felt contact in the phase
    replaces it, so the object's own grasp is the one recorded (felt at first contact, reading
    contact, the operator may let go before Fig. 5 decides: then it stands, undetermined). The paper's grasps close the glove,
    so the reaction felt is a positive T_r in a contact that began pushing (f_s > 0): the glove
    run into its open end stop on the way to the next object, and its rebound, are not the
    object's.
    """

    def __init__(self, perception_threshold: float) -> None:
        self.threshold = perception_threshold
        self.felt: dict[str, dict] = {}
        self.classes: dict[str, tuple[int, str]] = {}
        self._settled: set[str] = set()
        self._contact_pushing: bool | None = None  # how the current contact began
        self.peaks: dict[str, dict] = {}  # per grasp: the largest closing and force rise of its contact
        # per grasp: a felt contact that ended undecided (None), or set aside (its felt, class, peak)
        # while a later contact of the phase runs: it stands unless a later one is felt
        self._provisional: dict[str, tuple | None] = {}

    def add(self, phase: str, t_s: float, t_r: float, k_tm: int, object_class: ObjectClass,
            d_star_m: float, f_s_star_n: float, d_m: float, D: float, f_s_n: float,
            object_compression_m: float | None = None) -> None:
        grasp = GRASPS.get(phase)
        if object_class is ObjectClass.NONE:
            self._contact_pushing = None
        elif self._contact_pushing is None:
            self._contact_pushing = f_s_n > 0.0
            if grasp in self._provisional and self._provisional[grasp] is None:
                # a new contact after a felt one that ended undecided: set that one aside
                self._provisional[grasp] = (self.felt.pop(grasp), self.classes.pop(grasp), self.peaks.pop(grasp, None))
        if grasp is None or grasp in self._settled:
            return
        if object_class is not ObjectClass.NONE:
            kept = ObjectClass(self.classes.get(grasp, (1, "none"))[1])
            # A felt grasp keeps the class it reached; its k_tm is the latest of that class, so
            # mediated control's soft-at-d_t (k_tm 1 until the measured decision) takes Eq. 6's.
            if not (grasp in self.felt and kept.decided) or object_class is kept:
                self.classes[grasp] = (k_tm, object_class.value)
            self._update_peak(grasp, d_star_m - d_m, f_s_n - f_s_star_n, D)
        elif grasp in self.felt and grasp not in self._provisional:
            if self.classes.get(grasp, (1, ""))[1] == ObjectClass.UNDETERMINED.value:
                # Over before Fig. 5 could tell soft from hard: a reaction in free motion (f_s briefly
                # past f_pre while the piston accelerates), unless no later contact is felt.
                self._provisional[grasp] = None
                return
            self._settled.add(grasp)  # the felt grasp is over
            return
        else:
            self.peaks.pop(grasp, None)  # a contact that was never felt is not the grasp
            if self._provisional.get(grasp) is not None:  # the one set aside stands
                self.felt[grasp], self.classes[grasp], peak = self._provisional[grasp]
                if peak is not None:
                    self.peaks[grasp] = peak
                self._provisional[grasp] = None
        if grasp not in self.felt and t_r >= self.threshold and self._contact_pushing:
            self._provisional.pop(grasp, None)  # this contact is the object's grasp
            entry = {"t_s": round(t_s, 4), "compression_m": d_star_m - d_m, "D": D, "f_s_n": f_s_n,
                     "f_s_rise_n": f_s_n - f_s_star_n}
            if object_compression_m is not None:
                entry["object_compression_m"] = object_compression_m
            self.felt[grasp] = entry

    def _update_peak(self, grasp: str, compression_m: float, f_s_rise_n: float, D: float) -> None:
        peak = self.peaks.setdefault(grasp, {"compression_m": compression_m, "f_s_rise_n": f_s_rise_n, "D": D})
        if compression_m > peak["compression_m"]:
            peak["compression_m"], peak["D"] = compression_m, D
        peak["f_s_rise_n"] = max(peak["f_s_rise_n"], f_s_rise_n)

    def summary(self) -> dict:
        """Per grasp: ``felt_at`` (when T_r first reached the threshold), ``peak`` (over the felt
        grasp's contact: the largest d* − d, the largest f_s − f_s*, and D at that largest
        closing), k_tm and the class."""
        out = {}
        for grasp in GRASPS.values():
            k_tm, cls = self.classes.get(grasp, (1, "none"))
            out[grasp] = {"felt_at": self.felt.get(grasp), "peak": self.peaks.get(grasp) if grasp in self.felt else None,
                          "k_tm": k_tm, "class": cls}
        return out


def stepwise_holds(samples, min_cycles: int = 20) -> list[float]:
    """The reaction the operator holds at each step of the stepwise squeeze (C4): the median T_r
    over each stretch of the stick at centre on the object. ``samples``: (phase, Y_m, in a grasp,
    T_r) per cycle; stretches shorter than ``min_cycles`` are not holds."""
    holds, current = [], []
    for phase, y_m, grasping, t_r in samples:
        if phase == "C4" and abs(y_m) < 1e-3 and grasping:
            current.append(t_r)
        elif current:
            holds.append(current)
            current = []
    if current:
        holds.append(current)
    return [sorted(h)[len(h) // 2] for h in holds if len(h) > min_cycles]


def stepwise_peaks(samples, period_s: float) -> list[float]:
    """The largest |T_r| in each step (a squeeze and its hold, ``period_s`` long) of the stepwise
    squeeze; ``samples``: (t_s, T_r) over C4, the first at its start."""
    peaks: dict[int, float] = {}
    t0 = None
    for t_s, t_r in samples:
        t0 = t_s if t0 is None else t0
        k = int((t_s - t0) // period_s)
        peaks[k] = max(peaks.get(k, 0.0), abs(t_r))
    return [peaks[k] for k in sorted(peaks)]


def stepwise_figures(peaks: list[float], felt_at: float) -> dict:
    """The stepwise squeeze in three figures: its steps, those felt (peak T_r ≥ ``felt_at``), and
    those whose reaction rose over the step before (or reached the motor's limit)."""
    return {"stepwise_steps": len(peaks), "stepwise_felt": sum(p >= felt_at for p in peaks),
            "stepwise_rises": sum(b > a or b >= 0.999 for a, b in zip(peaks, peaks[1:]))}


def timeline_row(control: str, obj: str | None, phase: str, t_s: float, y_m: float, y_s_m: float,
                 ydot_s_mps: float, f_s_n: float, d_m: float, D: float, sample, gesture: str = "") -> dict:
    """One row of timeline.csv from a cycle's inputs and its ``ReactionSample`` (``gesture``: the
    operator's, by label)."""
    return {"control": control, "object": obj or "none", "phase": phase, "gesture": gesture, "t_s": round(t_s, 4),
            "Y_m": y_m,
            "y_s_m": y_s_m, "ydot_s_mps": ydot_s_mps, "f_s_n": f_s_n, "f_pre_n": sample.f_pre_n,
            "T": sample.gain, "T_r": sample.t_r, "k_tm": sample.k_tm, "d_m": d_m, "D": D,
            "object_class": sample.object_class.value}


def write_timeline(path, rows: list[dict], columns: list[str] | None = None) -> None:
    """The rows as CSV, floats to 6 significant digits; ``columns`` default the paper's."""
    import csv

    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns or TIMELINE_COLUMNS)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
