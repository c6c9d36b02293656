"""The slave's grasp guard: a contact the operator has not yet seen stops the glove's closing.

Over a delayed link the operator keeps closing for a whole round trip after a contact begins,
because the state that shows it, and the torque it brings, are still on their way. The slave has
the pressures without delay, so it runs Fig. 5's contact test (T > 0 by Eq. 3–4, d* the finger
distance in the last cycle with T = 0) on its own sensor data. A reaction is a contact once T has
stayed above 0 for ``confirm_s`` (a shorter one is the piston's own transient on the approach,
as when the operator slows the stick: holding on it would stop the glove short of the object,
and the master, told the guard holds, would render an object that is not there). Then the
guard remembers the seq of the first state that showed it and lets the glove close at most ``past_contact_m``
beyond d* until a command arrives that the master issued after it had received that state
(``Command.state_seq``): from then on the operator has felt it, and their squeeze goes through as
commanded, so a stepwise squeeze still works.

The contact lasts while the glove is on the object, whatever the force: a soft object held still
pushes back less than f_pre (T = 0), and that must neither end the hold nor make the squeeze that
follows a new contact, which would stop it again. It ends when the glove reopens ``reopen_m``
past d* (the object let go), or closes ``pass_through_m`` past the deepest point of the contact
with T = 0 (there was no object there: a brief reaction on the approach, whose hold stopped the
glove short of the real one); the next reaction is a new contact the master must see.

Under the law's default reading of Eq. 5 (``noticeable_torque = "classified"``) the operator
first feels a grasp when Fig. 5 classifies it, not at the contact: for a soft object d_t of
closing past d*. So there the state the master must have seen is the first that shows Fig. 5's
decision (d* − d > d_t, or f_s − f_s* > f_st), and the glove closes at most ``past_contact_m``
beyond where it was decided; until then the closing is the operator's, as without a delay.

A held glove restarts smoothly (``guarded_spool``): while held, the valve is neutral and the
servo is not stepped, so its integrator keeps what the closing needed; once the guard lets the
closing through, the reference it passes rises at most ``release_rate_per_s`` (Y_m per second)
to the operator's command. Restarting the servo from rest leaves an open-centre valve too little
pressure to squeeze on; restarting at the full command jolts the cylinder, and the jolt's force
rise reads as a hard object in Fig. 5.

The guard only ever slows or stops a closing the operator commanded: it passes a reference
between 0 and the commanded Y_m (the slave's spool then lies between neutral and the commanded
one); opening and neutral pass unchanged; it never moves a valve by itself, and the safety state
machine is untouched.
"""

from __future__ import annotations

from dataclasses import dataclass

from common import control_law as law
from common.classifier import fig5_decision
from common.config import bounded, check_bounds
from common.law_config import ControlLawConfig
from slave.servo import VelocityServo


@dataclass(frozen=True, slots=True)
class GuardConfig:
    past_contact_m: float = bounded(0.002, 0.0, 0.2)  # closing allowed beyond d* before the operator has seen it
    reopen_m: float = bounded(0.005, 0.0, 0.2)  # the glove this far open of d*: the object let go
    pass_through_m: float = bounded(0.01, 0.0, 0.2)  # closing this far past the deepest point with T = 0: no object
    release_rate_per_s: float = bounded(2.0, 0.01, 1000.0)  # the closing's rise once let through (Y_m per s)
    confirm_s: float = bounded(0.015, 0.0, 0.5)  # T > 0 this long before a reaction is a contact
    creep: float = bounded(0.0, 0.0, 0.9)  # share of the commanded Y_m let through where it holds (0: stop)

    def __post_init__(self) -> None:
        check_bounds(self)


class GraspGuard:
    """One per glove axis; ``observe`` every slave cycle, then ``limit`` the glove's command."""

    def __init__(self, cfg: GuardConfig, law_cfg: ControlLawConfig) -> None:
        self.cfg = cfg
        self._law = law_cfg
        self.contact_seq: int | None = None  # the first state that showed the current contact
        self.seen = False  # a command issued after the master received the awaited state has arrived
        self.d_star_m = float("nan")
        self._f_star_n = float("nan")
        self._at_decision = law_cfg.noticeable_torque == "classified"  # the operator feels Fig. 5's decision
        self._decided: tuple[int, float] | None = None  # (seq, d) of the first state Fig. 5 decided in
        self.held = 0  # cycles the guard held a closing (a figure for reports)
        self._deepest_m = float("nan")  # the smallest d with T > 0 in the contact
        self._d_free_m = float("nan")  # d in the last cycle with T = 0
        self._f_free_n = float("nan")  # and f_s
        self._ramp: float | None = None  # the closing reference while it rises after a hold
        self._onset: tuple[float, int, float] | None = None  # (t, seq, d*) of a reaction not yet confirmed
        self.holding = False  # this cycle's ``limit`` held the closing

    def observe(self, t_s: float, state_seq: int, ydot_s_mps: float, f_s_n: float, d_m: float) -> None:
        """This cycle's sensor data, and the seq of the state that will carry them."""
        self.holding = False  # until this cycle's ``limit`` says otherwise
        f_pre = float(law.f_pre_n.scalar(ydot_s_mps, self._law.f_pre, self._law, f_s_n))
        touching = float(law.overall_gain.scalar(f_s_n, f_pre, self._law)) > 0.0
        if self.contact_seq is not None and self._ended(d_m, touching):
            self.contact_seq = None
        if self.contact_seq is None and self._onset is not None and not touching:
            self._onset = None  # T back to 0 within ``confirm_s``: a blip on the approach, not a contact
        if touching:
            if self.contact_seq is None and self._onset is None:
                free = self._d_free_m == self._d_free_m  # NaN: a reaction from the first sample
                self._onset = (t_s, state_seq, self._d_free_m if free else d_m)
                self._f_star_n, self._decided = (self._f_free_n if free else f_s_n), None
            d_star = self.d_star_m if self.contact_seq is not None else self._onset[2]
            if self._decided is None and fig5_decision(d_star, self._f_star_n, d_m, f_s_n, self._law).decided:
                self._decided = (state_seq, d_m)
            if self.contact_seq is None and t_s - self._onset[0] >= self.cfg.confirm_s - 1e-9:
                _, first_seq, d_star = self._onset
                self.contact_seq, self.seen, self.d_star_m, self._deepest_m = first_seq, False, d_star, d_m
                self._onset = None
            if self.contact_seq is not None:
                self._deepest_m = min(self._deepest_m, d_m)
        else:
            self._d_free_m, self._f_free_n = d_m, f_s_n

    @property
    def awaited(self) -> tuple[int, float] | None:
        """(seq, d) of the state the master must have seen before the closing goes on past d
        (``past_contact_m`` allowed): the contact's first, or under reading classified the first
        that showed Fig. 5's decision; None: no such state yet."""
        if self.contact_seq is None:
            return None
        if self._at_decision:
            return self._decided
        return self.contact_seq, self.d_star_m

    def _ended(self, d_m: float, touching: bool) -> bool:
        if d_m > self.d_star_m + self.cfg.reopen_m:
            return True
        return not touching and d_m < self._deepest_m - self.cfg.pass_through_m

    def limit(self, y_m: float, cmd_state_seq: int, d_m: float, dt_s: float) -> float:
        """The glove command the servo may follow this cycle: ``y_m`` (closing: y_m > 0), or less."""
        awaited = self.awaited
        if awaited is not None and cmd_state_seq >= awaited[0]:
            self.seen = True
        self.holding = False
        if y_m <= 0.0:
            self._ramp = None
            return y_m
        if awaited is not None and not self.seen and d_m <= awaited[1] - self.cfg.past_contact_m:
            self.held += 1
            self.holding = True
            self._ramp = y_m * self.cfg.creep
            return self._ramp
        if self._ramp is None:
            return y_m
        self._ramp = min(y_m, self._ramp + self.cfg.release_rate_per_s * dt_s)
        y, self._ramp = self._ramp, (None if self._ramp >= y_m else self._ramp)
        return y


def guarded_spool(guard: GraspGuard, servo: VelocityServo, y_m: float, cmd_state_seq: int, d_m: float,
                  ydot_s_mps: float, dt_s: float) -> tuple[float, float]:
    """The glove's spool under the guard, and the one the servo asks for the operator's ``y_m``.

    The servo follows the guard's reference; where the guard holds the closing (its reference
    inside the servo's neutral band) the valve is neutral and the servo is not stepped. The spool
    never exceeds the commanded one: it lies between neutral and it.
    """
    commanded = servo.peek(y_m, ydot_s_mps, dt_s)
    y_ref = guard.limit(y_m, cmd_state_seq, d_m, dt_s)
    if y_ref == y_m:
        return servo.update(y_m, ydot_s_mps, dt_s), commanded
    if y_ref < servo.cfg.neutral_band:
        return 0.0, commanded
    spool = servo.update(y_ref, ydot_s_mps, dt_s)
    return max(0.0, min(spool, commanded)), commanded
