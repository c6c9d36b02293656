"""The slave's grasp guard: a contact the operator has not yet seen stops the glove's closing.

Over a delayed link the operator keeps closing for a whole round trip after a contact begins,
because the state that shows it, and the torque it brings, are still on their way. The slave has
the pressures without delay, so it runs Fig. 5's classifier (``common.classifier``) on its own
sensor data. When a contact begins (T > 0), it remembers the seq of the first state that shows it
and lets the glove close at most ``past_contact_m`` beyond d* (the finger distance just before
the contact) until a command arrives that the master issued after it had received that state
(``Command.state_seq``): from then on the operator has felt it, and their squeeze goes through as
commanded, so a stepwise squeeze still works. The contact ends when the classifier releases it.
A contact that returns after T stayed 0 for ``new_contact_after_s`` (the classifier still holding
the grasp) is a new one: the master must see it too, and d* is where the glove was just before
it. (A brief reaction in free motion, the guard's hold then stopping the glove short of the
object, must not let the real contact's squeeze through unseen.)

The guard only ever slows or stops a closing the operator commanded: where it holds, the glove's
valve goes neutral instead of the servo's spool, or, with ``creep`` > 0, to that share of it (the
glove keeps closing slowly, so the contact's force stays that of a closing glove); the servo's
integrator restarts from rest, so nothing winds up against the hold. Every applied spool lies
between neutral and the commanded one; opening passes unchanged; it never moves a valve by
itself, and the safety state machine is untouched.
"""

from __future__ import annotations

from dataclasses import dataclass

from common import control_law as law
from common.classifier import GraspClassifier, ObjectClass
from common.config import bounded, check_bounds
from common.law_config import ControlLawConfig


@dataclass(frozen=True, slots=True)
class GuardConfig:
    past_contact_m: float = bounded(0.01, 0.0, 0.2)  # closing allowed beyond d* before the operator has seen it
    new_contact_after_s: float = bounded(0.1, 0.0, 10.0)  # T = 0 this long, then T > 0: a new contact
    creep: float = bounded(0.0, 0.0, 0.9)  # share of the commanded spool let through where it holds (0: stop)

    def __post_init__(self) -> None:
        check_bounds(self)


class GraspGuard:
    """One per glove axis; ``observe`` every slave cycle, then ask whether it ``holds`` the command."""

    def __init__(self, cfg: GuardConfig, law_cfg: ControlLawConfig) -> None:
        self.cfg = cfg
        self._law = law_cfg
        self._classifier = GraspClassifier(law_cfg)
        self.contact_seq: int | None = None  # the first state that showed the current contact
        self.d_star_m = float("nan")
        self.held = 0  # cycles the guard held a closing (a figure for reports)
        self._d_free_m = float("nan")  # d in the last cycle with T = 0

    def observe(self, t_s: float, state_seq: int, ydot_s_mps: float, f_s_n: float, d_m: float) -> None:
        """This cycle's sensor data, and the seq of the state that will carry them."""
        f_pre = float(law.f_pre_n(ydot_s_mps, self._law.f_pre, self._law, f_s_n))
        gain = float(law.overall_gain(f_s_n, f_pre, self._law))
        paused_since = self._classifier.zero_since_s  # T = 0 within the contact since (None: it is not)
        c = self._classifier.update(t_s, gain, d_m, f_s_n, 0.0)
        if c.object_class is ObjectClass.NONE:
            self.contact_seq = None
        elif self.contact_seq is None:
            self.contact_seq, self.d_star_m = state_seq, c.d_star_m
        elif gain > 0.0 and paused_since is not None and t_s - paused_since >= self.cfg.new_contact_after_s:
            self.contact_seq, self.d_star_m = state_seq, self._d_free_m
        if gain <= 0.0:
            self._d_free_m = d_m

    def holds(self, y_m: float, cmd_state_seq: int, d_m: float) -> bool:
        """Whether the operator's glove command ``y_m`` (closing: y_m > 0) is held at neutral."""
        if y_m <= 0.0 or self.contact_seq is None or cmd_state_seq >= self.contact_seq:
            return False
        if d_m > self.d_star_m - self.cfg.past_contact_m:
            return False
        self.held += 1
        return True
