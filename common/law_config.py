"""The one typed, validated configuration of the control law, with the paper's values as defaults.

Every reading of the paper that control-law.md marks as ambiguous is a switch here:

- ``f_pre_velocity``: ``"mps"`` (default) evaluates Eq. 4 with ẏ_s in m/s, the only unit that
  keeps f_pre inside the cylinder's force range (3.78 kN at 0.1 m/s); ``"normalised"`` feeds it
  the non-dimensional Ẏ_s = ẏ_s / ẏ_0s that the paper's notation suggests.
- ``force_term``: ``"normalised"`` (default) uses F_s = f_s / f_e_max (f_s ≥ 0) or f_s / |f_c_max|
  (f_s < 0) with k_tm = 1 in conventional control; ``"torque"`` reads Eq. 2 literally in Nm,
  τ_r = T·{k_pm·(Y_m − Ẏ_s) + k_tm·k_f·f_s}, with k_pm = K_p·τ_0r and k_f = ``k_f_nm_per_n``,
  then T_r = τ_r / τ_0r.
- ``rest_band_mps``: Eq. 4 switches branch at ẏ_s = 0, so at rest the velocity estimate's noise
  flips f_pre between +0.68 and −0.88 kN and T chatters while an object is held. Within this band
  (the estimator's noise floor) the piston is taken to be at rest and f_pre is the rest
  threshold c0 of the direction f_s pushes in. 0 gives the literal switch at ẏ_s = 0.
- ``eq6_average_s``: Eq. 6 divides by T_r,conv(k_tm = 1) "when the object is found soft", a
  single cycle whose value carries the velocity estimate's noise through K_p·(Y_m − Ẏ_s), so
  k_tm near a rounding boundary changed with the timing of that one cycle. The default takes
  the mean of T_r,conv over the grasp's last 50 ms (at most); 0 uses the single cycle.
- ``noticeable_torque``, where Eq. 5's τ_s enters. ``"classified"`` (default): sign(f_s)·T_s is
  added to T_r,conv(k_tm) from the moment Fig. 5 classifies the grasp (soft: d* − d > d_t; hard:
  f_s − f_s* > f_st), not before. The paper's improved run decides it (Section 5, Fig. 10(c)): the
  tyre and the foam were both first felt at d* − d = 20 mm, which is d_t, at small forces, and the
  concrete as in the conventional run; the operator felt the grasp exactly when the glove told
  soft from hard. ``"contact"``: T_s added whenever T > 0, so a grasp is felt at first contact,
  about 1 mm of closing, earlier than the paper's operator (teleforce's earlier default, kept as
  an option beyond the paper; the work axes use it, where no grasp is classified).
  ``"literal"``: Eq. 5 as printed, T·{K_p(Y_m − Ẏ_s) + k_tm·F_s + T_s}; T is a few hundredths
  when a soft grasp begins, so T·T_s stays far below T_s and Section 5's early feel cannot follow.
- ``eq6_reaction``, which T_r Eq. 6 divides T_g by: ``"eq2"`` (default), T_r,conv with k_tm = 1;
  ``"eq5"``, the improved T_r (the paper computes the improved run's T_r by Eq. 5) with k_tm = 1
  as it stands before the grasp is classified. Under the default ``classified`` reading the two
  are the same number. Under ``contact`` Eq. 5's T_r already holds T_s, above T_g = 0.04, so
  k_tm would always be 1: Section 4's condition T_g ≥ T_r is what rules that pairing out.
  Section 5's gains follow from Eq. 2's value at the instant of classification with the velocity
  term small: the tyre's 0.5 kN over f_s* at f_s 2.0 kN gives T·F_s about 0.008, and 0.04 over it
  5, as reported; the foam's 0.16 kN over an f_s* near 1 kN gives about 0.0015, and 27 (25).
- ``grasp_end``, when Fig. 5's grasp is over and k_tm resets. ``"reopened"`` (default): T = 0 for
  ``release_hold_s`` ends it, but the hold does not run while the piston is still with the glove
  closed past d* (a squeeze paused on the object); a glove that moves on, opening or closing
  freely, ends it. The paper's stepwise squeeze decides it (Section 5, Fig. 10(d)): C4 is one
  grasp with one k_tm, 22, though between its squeezes the stick is at centre, the piston at
  rest, and a sponge held that lightly pushes back less than Eq. 4's rest threshold, so T falls
  to 0 at every hold. ``"t_zero"``: T = 0 for ``release_hold_s`` ends any grasp, Fig. 5 read
  literally (each step of C4 a new grasp, its d* where the last hold left the glove).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

from common.axes import ARM, BOOM, SWING
from common.config import bounded, check_bounds, finite, require
from common.kinematics import BoomArm, gravity_basis

Mode = Literal["conventional", "improved"]


@dataclass(frozen=True, slots=True)
class FPreCurve:
    """Paper Eq. 4: f_pre = c2·ẏ² + c1·ẏ + c0 per direction, in N (ẏ as set by f_pre_velocity).

    ``expand_n`` applies for ẏ_s ≥ 0, ``contract_n`` for ẏ_s < 0; each is (c2, c1, c0).
    The defaults are the paper's fork-glove fit (kN coefficients × 10³).
    """

    expand_n: tuple[float, float, float] = (-150e3, 46e3, 680.0)
    contract_n: tuple[float, float, float] = (1.1e3, 38.7e3, -880.0)

    def __post_init__(self) -> None:
        for name in ("expand_n", "contract_n"):
            coeffs = getattr(self, name)
            require(len(coeffs) == 3, f"f_pre.{name} needs three coefficients (c2, c1, c0)")
            for c in coeffs:
                finite(c, f"f_pre.{name}")
        require(self.expand_n[2] >= 0.0, "f_pre.expand_n offset c0 must be >= 0 (a threshold above rest)")
        require(self.contract_n[2] <= 0.0, "f_pre.contract_n offset c0 must be <= 0 (a threshold below rest)")


@dataclass(frozen=True, slots=True)
class AxisLaw:
    """Swing, boom or arm: the work reaction felt on its stick (off until calibrated).

    Its own Eq. 4 threshold per direction and Eq. 3 force limits (the cylinder's stall forces),
    written by ``teleforce calibrate f-pre --axis``. Readings:

    - ``gravity``: ``"compensated"`` (default) takes the linkage's gravity, from the pose and the
      fitted mass moments ``q_boom_kgm``/``q_arm_kgm`` (``common.kinematics.gravity_basis``), off
      f_s before Eq. 3; ``"pose"`` leaves f_s as measured and takes the pose into the threshold
      instead, f_pre(ẏ) + gravity(pose) (Eq. 3 then compares magnitudes against a threshold whose
      sign gravity can turn); ``"none"`` uses f_s as measured against f_pre(ẏ) alone (the
      threshold then has to cover gravity's whole spread over the workspace).
    - ``noticeable_torque`` and ``variable_gain``: the glove's T_s step and Eq. 6's k_tm are a
      grasping method; on these axes they are off unless set (the reaction is Eq. 2's).
    """

    enabled: bool = False
    f_pre: FPreCurve = field(default_factory=FPreCurve)
    f_e_max_n: float = 11.7e3
    f_c_max_n: float = -6.8e3
    gravity: Literal["compensated", "pose", "none"] = "compensated"
    q_boom_kgm: float = 0.0
    q_arm_kgm: float = 0.0
    noticeable_torque: bool = False
    variable_gain: bool = False

    def __post_init__(self) -> None:
        for name in ("f_e_max_n", "f_c_max_n", "q_boom_kgm", "q_arm_kgm"):
            finite(getattr(self, name), name)
        require(self.f_e_max_n > 0.0 > self.f_c_max_n, "need f_e_max_n > 0 > f_c_max_n")
        require(self.f_c_max_n < self.f_pre.contract_n[2] and self.f_pre.expand_n[2] < self.f_e_max_n,
                "f_pre at rest must lie between f_c_max_n and f_e_max_n")

    def gravity_n(self, linkage: BoomArm, axis: int, strokes) -> float:
        """What gravity puts on this axis's cylinder in the pose ``strokes`` (0 with reading none)."""
        if self.gravity == "none" or axis not in (BOOM, ARM):
            return 0.0
        b = gravity_basis(linkage, axis, strokes[BOOM], strokes[ARM])
        return self.q_boom_kgm * b[0] + self.q_arm_kgm * b[1]


@dataclass(frozen=True, slots=True)
class ControlLawConfig:
    """Parameters of the reaction-torque law (paper Eqs. 2–6); defaults are the paper's."""

    mode: Mode = "improved"
    f_e_max_n: float = 11.7e3  # largest driving force, expanding
    f_c_max_n: float = -6.8e3  # largest driving force, contracting
    tau_0r_nm: float = 0.57  # standard reaction torque
    t_s: float = 0.17  # noticeable torque, τ_s / τ_0r (measured by `teleforce calibrate perception`)
    t_g: float = 0.04  # target torque of the soft-object gain, Eq. 6
    d_t_m: float = 0.02  # closing beyond d* that marks a soft object
    f_st_n: float = 2000.0  # force rise beyond f_s* that marks a hard object
    # velocity-error gain K_p (non-dimensional); the paper gives none, and its figures leave it loose
    # (freed in the identification it wandered from 0.6 to 5.6), so it is 1 (paper-targets.toml)
    k_p: float = bounded(1.0, 0.0, 20.0)
    y_0m_m: float = 0.06  # standard joystick displacement
    y_0s_m: float = 0.3  # standard piston displacement
    ydot_0s_mps: float = 0.1  # standard piston velocity
    k_tm_max: int = 50  # cap on Eq. 6's gain when T_r,conv(k_tm = 1) is vanishingly small
    release_hold_s: float = 0.2  # T must stay 0 this long before a grasp ends (contact-edge noise)
    eq6_average_s: float = 0.05  # Eq. 6's T_r,conv is its mean over this much of the grasp so far
    f_pre: FPreCurve = field(default_factory=FPreCurve)
    f_pre_velocity: Literal["mps", "normalised"] = "mps"
    rest_band_mps: float = 0.002
    force_term: Literal["normalised", "torque"] = "normalised"
    k_f_nm_per_n: float = 0.57 / 11.7e3  # only for force_term = "torque": τ_0r per f_e_max
    noticeable_torque: Literal["classified", "contact", "literal"] = "classified"
    eq6_reaction: Literal["eq2", "eq5"] = "eq2"
    grasp_end: Literal["reopened", "t_zero"] = "reopened"
    # The other axes (the whole machine felt) and the boom–arm geometry their gravity needs
    swing: AxisLaw = field(default_factory=AxisLaw)
    boom: AxisLaw = field(default_factory=AxisLaw)
    arm: AxisLaw = field(default_factory=AxisLaw)
    linkage: BoomArm = field(default_factory=BoomArm)  # geometry only: the masses are the axes' q

    def __post_init__(self) -> None:
        check_bounds(self)
        for name in ("f_e_max_n", "f_c_max_n", "tau_0r_nm", "t_s", "t_g", "d_t_m", "f_st_n", "k_p",
                     "y_0m_m", "y_0s_m", "ydot_0s_mps", "release_hold_s", "eq6_average_s", "k_f_nm_per_n", "rest_band_mps"):
            finite(getattr(self, name), name)
        require(self.mode in ("conventional", "improved"), f"mode must be conventional or improved, got {self.mode!r}")
        require(self.noticeable_torque in ("classified", "contact", "literal"),
                f"noticeable_torque must be classified, contact or literal, got {self.noticeable_torque!r}")
        require(self.eq6_reaction in ("eq2", "eq5"), f"eq6_reaction must be eq2 or eq5, got {self.eq6_reaction!r}")
        require(self.grasp_end in ("reopened", "t_zero"), f"grasp_end must be reopened or t_zero, got {self.grasp_end!r}")
        require(self.f_e_max_n > 0.0, "f_e_max_n must be > 0")
        require(self.f_c_max_n < 0.0, "f_c_max_n must be < 0")
        require(self.tau_0r_nm > 0.0, "tau_0r_nm must be > 0")
        require(0.0 <= self.t_s < 1.0, "t_s must lie in [0, 1)")
        require(0.0 < self.t_g <= 1.0, "t_g must lie in (0, 1]")
        require(self.d_t_m > 0.0 and self.f_st_n > 0.0, "d_t_m and f_st_n must be > 0")
        require(self.k_p >= 0.0, "k_p must be >= 0")
        require(min(self.y_0m_m, self.y_0s_m, self.ydot_0s_mps) > 0.0, "standard values must be > 0")
        require(self.k_tm_max >= 1, "k_tm_max must be >= 1")
        require(self.release_hold_s >= 0.0, "release_hold_s must be >= 0")
        require(0.0 <= self.eq6_average_s <= 1.0, "eq6_average_s must lie in [0, 1] s")
        require(self.k_f_nm_per_n > 0.0, "k_f_nm_per_n must be > 0")
        require(self.rest_band_mps >= 0.0, "rest_band_mps must be >= 0")
        # Eq. 3 divides by (f_e_max − f_pre) and (f_c_max − f_pre): f_pre at rest must lie inside.
        require(self.f_pre.expand_n[2] < self.f_e_max_n, "f_pre at rest must stay below f_e_max_n")
        require(self.f_pre.contract_n[2] > self.f_c_max_n, "f_pre at rest must stay above f_c_max_n")

    def axis_law(self, axis: int) -> AxisLaw | None:
        """Swing's, boom's or arm's law (None for the glove, whose law is this config itself)."""
        return {SWING: self.swing, BOOM: self.boom, ARM: self.arm}.get(axis)

    def work_force_n(self, axis: int, f_s_n: float, strokes) -> float:
        """An axis's f_s as its law sees it: with the linkage's gravity for the pose ``strokes``
        taken off where that axis's law compensates it (the glove's f_s as measured)."""
        a = self.axis_law(axis)
        return f_s_n if a is None or a.gravity != "compensated" else f_s_n - a.gravity_n(self.linkage, axis, strokes)

    def threshold_shift_n(self, axis: int, strokes) -> float:
        """What an axis's threshold moves by in the pose ``strokes``: the linkage's gravity where
        that axis's law takes the pose into its threshold (reading pose), else 0."""
        a = self.axis_law(axis)
        return 0.0 if a is None or a.gravity != "pose" else a.gravity_n(self.linkage, axis, strokes)

    def for_axis(self, axis: int) -> ControlLawConfig:
        """This law as it applies to one of the other axes: its threshold and force limits; Eq. 2's
        reaction, with the noticeable torque only where that axis's reading turns it on, and then at
        contact: Fig. 5 is the glove's (these axes feel ground, wall and load, no grasp to classify,
        and the glove's finger distance says nothing of their contacts)."""
        a = self.axis_law(axis)
        if a is None:
            return self
        return replace(self, mode="improved" if a.noticeable_torque else "conventional", noticeable_torque="contact",
                       grasp_end="t_zero",
                       f_pre=a.f_pre, f_e_max_n=a.f_e_max_n, f_c_max_n=a.f_c_max_n)
