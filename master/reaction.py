"""One axis's reaction law per control cycle: f_pre, T, the classifier and T_r together.

This is what the master runs for each joystick axis; the pieces are the pure functions of
``control_law`` and the state machine of ``classifier``. In conventional mode the classifier
still runs (its class drives the display's colour prompt) but k_tm = 1 is applied.
"""

from __future__ import annotations

from dataclasses import dataclass

from common import control_law as law
from common.classifier import Classification, GraspClassifier, ObjectClass
from common.law_config import ControlLawConfig, FPreCurve


@dataclass(frozen=True, slots=True)
class ReactionSample:
    f_pre_n: float
    gain: float  # T
    t_r: float  # saturated reaction torque, units of τ_0r
    t_r_conv_unit: float  # T_r,conv with k_tm = 1, unsaturated (Eq. 6's divisor under reading eq6_reaction = eq2)
    k_tm: int  # the gain applied this cycle
    object_class: ObjectClass
    d_star_m: float
    f_s_star_n: float


class AxisReaction:
    """The reaction-torque law of one cylinder, with its own f_pre curve."""

    def __init__(self, cfg: ControlLawConfig, curve: FPreCurve | None = None, variable_gain: bool = True) -> None:
        self.cfg = cfg
        self.curve = cfg.f_pre if curve is None else curve
        self.classifier = GraspClassifier(cfg)
        self.variable_gain = variable_gain  # off: k_tm = 1 whatever the class (the other axes' default)

    def step(self, t_s: float, y_m: float, ydot_s_mps: float, f_s_n: float,
             d_m: float, classified: Classification | None = None, held: bool = False,
             f_pre_shift_n: float = 0.0) -> ReactionSample:
        """One cycle. ``y_m`` is the non-dimensional joystick command Y_m. ``classified``: Fig. 5's
        result from elsewhere (mediated: the measured states'), instead of this axis's own; ``held``:
        see ``GraspClassifier.update``; ``f_pre_shift_n``: added to Eq. 4's threshold (the pose's
        gravity, ``ControlLawConfig.threshold_shift_n``)."""
        cfg = self.cfg
        f_pre = float(law.f_pre_n.scalar(ydot_s_mps, self.curve, cfg, f_s_n - f_pre_shift_n)) + f_pre_shift_n
        gain = float(law.overall_gain.scalar(f_s_n, f_pre, cfg))
        ydot_s = ydot_s_mps / cfg.ydot_0s_mps
        conv_unit = float(law.reaction_conventional.scalar(gain, y_m, ydot_s, f_s_n, 1, cfg))
        eq6_unit = conv_unit  # Eq. 6's T_r (reading eq6_reaction): Eq. 2's, or Eq. 5's before classification
        if cfg.eq6_reaction == "eq5" and cfg.mode == "improved":
            eq6_unit = float(law.reaction_improved.scalar(gain, y_m, ydot_s, f_s_n, 1, cfg))
        at_rest = abs(ydot_s_mps) < cfg.rest_band_mps
        c = classified or self.classifier.update(t_s, gain, d_m, f_s_n, eq6_unit, held, at_rest)
        if cfg.mode == "improved":
            k_tm = c.k_tm if self.variable_gain else 1
            raw = law.reaction_improved.scalar(gain, y_m, ydot_s, f_s_n, k_tm, cfg, c.object_class.decided)
        else:
            k_tm = 1
            raw = conv_unit
        t_r = float(law.saturate.scalar(raw))
        return ReactionSample(f_pre, gain, t_r, conv_unit, k_tm, c.object_class, c.d_star_m, c.f_s_star_n)
