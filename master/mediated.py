"""Mediated control's glove reaction: the feel from the local model, the object's class from the measurement.

Two halves, each on the data it can trust:

- **T_r** comes from the grasp the master's local model predicts now (``master.grasp_model``):
  Eq. 2–5 on d̂ and f̂_s every cycle, so the noticeable torque arrives when the operator's own
  command makes the contact, not a round trip later.
- **Fig. 5's classification and Eq. 6's k_tm** come from the measured states, each with the
  command its echo shows applied: Y_m − Ẏ_s and f_s then belong to the same instant, as they
  do at the slave. They are timed by their own stamps, the slave's cycles: an in-order link
  delivers them in bursts, and timed by arrival Eq. 6's 50 ms held anything from one state to a
  whole burst. The prediction cannot classify: while the slave's guard holds the glove, the
  object has not been squeezed, its stiffness is unknown, and a k_tm from the predicted force
  would be a guess. Fig. 5's d* is the slave's (``State.contact_d_m``): it sees every cycle
  without delay, where the master, over a jittered link, keeps only the newest of the states that
  arrive, and its last one with T = 0 can lie a centimetre before the contact.

While the model holds an object, the measured grasp lasts and the class it reached stays with it:
held still by the guard, the object's force falls below f_pre, and that must neither end the
grasp (which would move Fig. 5's d* to where the guard stopped the glove) nor undo its class;
until the measurement classifies the contact, it is undetermined, k_tm = 1. Under the law's
default reading of Eq. 5 the grasp is felt when Fig. 5 decides it; the model's glove passing d_t
beyond the contact is that moment as the operator makes it, so it is rendered soft then, with
k_tm 1, until the measured decision brings its k_tm.
"""

from __future__ import annotations

from common.classifier import Classification, ObjectClass
from common.law_config import ControlLawConfig
from master.grasp_model import GraspModel, ModelConfig, Prediction
from master.reaction import AxisReaction, ReactionSample


class MediatedReaction:
    """The glove's reaction law under mediated control; ``on_command``, ``on_state``, then ``step``."""

    def __init__(self, law_cfg: ControlLawConfig, model_cfg: ModelConfig | None = None) -> None:
        self.model = GraspModel(law_cfg, model_cfg)
        self._law = law_cfg
        self._measured = AxisReaction(law_cfg)  # Fig. 5 on the measured states
        self._render = AxisReaction(law_cfg)
        self._latest: Classification | None = None  # the measured states' newest result
        self._stamp_s = float("-inf")  # the newest measured state's stamp
        self._kept: Classification | None = None  # the class the model's object reached
        self.prediction: Prediction | None = None

    @property
    def measured(self) -> Classification | None:
        """Fig. 5's newest result on the measured states (None before the first)."""
        return self._latest

    def on_command(self, seq: int, y_m: float, dt_s: float) -> None:
        self.model.on_command(seq, y_m, dt_s)

    def on_state(self, rx_s: float, stamp_s: float, cmd_seq: int, d_m: float, f_s_n: float, ydot_s_mps: float,
                 guard_holding: bool, y_m_now: float, contact_d_m: float = -1.0, cmd_stamp_s: float = 0.0) -> None:
        """A new measured state (``cmd_seq`` −1 when its echo is not of this master's commands;
        ``contact_d_m`` the slave's d* of the contact its guard has seen, −1: none; ``cmd_stamp_s``
        the echoed command's send stamp, 0: unknown)."""
        self.model.on_state(rx_s, stamp_s, cmd_seq, d_m, f_s_n, ydot_s_mps, guard_holding, contact_d_m > -1.0,
                            cmd_stamp_s)
        if stamp_s < self._stamp_s:  # the slave's clock went back (its host restarted): a new run
            self._measured = AxisReaction(self._law)
        self._stamp_s = stamp_s
        y_applied = self.model.applied_y_m
        s = self._measured.step(stamp_s, y_m_now if y_applied is None else y_applied, ydot_s_mps, f_s_n, d_m,
                                held=self.model.object is not None)
        self._latest = Classification(s.k_tm, s.object_class, s.d_star_m, s.f_s_star_n)
        if contact_d_m > -1.0:
            self._latest = self._measured.classifier.anchor(contact_d_m)

    def step(self, now_s: float, dt_s: float, y_m: float) -> ReactionSample | None:
        """This cycle's reaction from the prediction (None before the first state)."""
        p = self.prediction = self.model.predict(now_s, dt_s)
        if p is None:
            return None
        return self._render.step(now_s, y_m, self.model.measured_ydot_mps, p.f_s_n, p.d_m, self._classification(p))

    def _classification(self, p: Prediction) -> Classification | None:
        latest = self._latest
        if not p.contact:
            self._kept = None
            return latest
        if self._kept is not None and self._kept.object_class.decided:
            return self._kept
        if latest is not None and latest.object_class is not ObjectClass.NONE:
            self._kept = latest
        contact_m = self.model.object.contact_m
        if self._law.noticeable_torque == "classified" and contact_m - p.d_m > self._law.d_t_m:
            # The model's glove is d_t past the contact: Fig. 5 will call it soft when the state
            # that shows it arrives, half a round trip on. The operator feels it now, as without a
            # delay; the measured class and k_tm follow (k_tm = 1 until then).
            d_star = self._kept.d_star_m if self._kept is not None else contact_m
            return Classification(1, ObjectClass.SOFT, d_star, float("nan"))
        return self._kept or Classification(1, ObjectClass.UNDETERMINED, contact_m, float("nan"))
