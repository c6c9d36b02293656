"""The simulated mini excavator: four valve-driven cylinders, the fork glove and an object.

Built from a plant (``slave.sim.plant.MachineConfig``, the machine as data; the default is the
paper's machine as identified), it steps in simulated time at ``step_s`` (2.5 ms by default; boom
and arm at ``contact_step_s`` while the glove presses on the ground) and reports what the real
machine's sensors would: strokes and chamber pressures, with noise and quantisation. It takes
spool commands in [−1, 1] per axis (0 = neutral), as the real valve drivers do.
"""

from __future__ import annotations

import math

import numpy as np

from common.axes import ARM, AXES, BOOM, GLOVE, SWING
from common.config import require
from slave.sim import hydraulics as hy
from slave.sim.objects import GraspObject
from slave.sim.plant import MachineConfig, default_plant
from slave.sim.sensors import SensorModel


GROUND_CLEARANCE_M = 0.1  # boom and arm step free while the glove is this far above the ground
MAX_FREE_ADVANCE_S = 0.05  # and the advance short enough that it cannot travel as far (2 m/s)


class ObjectDoesNotFit(ValueError):
    """An object put between forks that are not open wide enough for it."""


class SimulatedMachine:
    """The plant. ``command`` spools, ``advance`` time, ``sense`` what the sensors report."""

    def __init__(self, cfg: MachineConfig | None = None, seed: int = 0) -> None:
        self.cfg = cfg if cfg is not None else default_plant()
        self._sensors = SensorModel(self.cfg.sensors, np.random.default_rng(seed))
        self._cylinders = self.cfg.cylinders  # a property that builds its tuple: once, not per step
        self._stroke_max = [c.geometry.stroke_m for c in self._cylinders]
        self.t_s = 0.0
        self.object: GraspObject | None = None
        self._y_touch_m = 0.0  # the glove's stroke where the object is touched (place_object)
        self._object_compression_m = 0.0  # the object's own share of the closing (forks in series)
        self.spools = [0.0] * len(AXES)  # commanded
        self.spool_positions = [0.0] * len(AXES)  # actual, lagging the command
        self.states = [hy.CylinderState(y_m=y) for y in self.cfg.initial_stroke_m]
        self.payload_kg = 0.0  # a load held in the glove and off the ground (its weight on boom and arm)
        self.ground_normal_n = 0.0  # what the ground pushes back on the glove with
        self.grip_n = 0.0  # the forks' squeeze on the object
        self._linkage_gravity_n = [0.0] * len(AXES)
        self._gravity_pose: tuple[float, float, float] | None = None
        self._locked: list[tuple | None] = [None] * len(AXES)  # per axis: the last locked step's inputs and result
        self._clear_m: float | None = None  # the glove's height above the ground, once per advance when asked
        self._update_linkage_gravity()
        for i in range(len(AXES)):  # settle the locked chambers onto their loads
            self.states[i] = self._step_axis(i, 0.0, self.cfg.step_s)

    def command(self, spools: list[float] | tuple[float, ...]) -> None:
        require(len(spools) == len(AXES), f"need {len(AXES)} spool commands")
        self.spools = [max(-1.0, min(1.0, float(u))) for u in spools]

    def place_object(self, obj: GraspObject | None) -> None:
        """Put an object between the forks (or take it away); the glove must be open enough."""
        if obj is not None and obj.width_m > self.finger_distance_m:
            raise ObjectDoesNotFit(f"cannot place the {obj.name} ({obj.width_m} m): the glove is open only "
                             f"{self.finger_distance_m:.3f} m")
        self.object = obj
        self._object_compression_m = 0.0
        self._y_touch_m = self._touching_stroke_m(obj) if obj is not None else self._stroke_max[GLOVE]

    def _touching_stroke_m(self, obj: GraspObject) -> float:
        """The glove's stroke at which its fingers are ``obj``'s width apart (d falls as y grows),
        a little short: free steps stop there and contact steps begin."""
        lo, hi = 0.0, self._stroke_max[GLOVE]
        if self.cfg.linkage.finger_distance_m(hi) >= obj.width_m:
            return hi
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if self.cfg.linkage.finger_distance_m(mid) > obj.width_m:
                lo = mid
            else:
                hi = mid
        return max(0.0, lo - 1e-6)

    @property
    def finger_distance_m(self) -> float:
        return self.cfg.linkage.finger_distance_m(self.states[GLOVE].y_m)

    def driving_force_n(self, axis: int) -> float:
        return self.states[axis].driving_force_n(self._cylinders[axis].geometry)

    def object_compression_m(self) -> float:
        """How far the object itself is squeezed (the forks' deflection not included)."""
        return self._object_compression_m if self.object is not None else 0.0

    def advance(self, duration_s: float) -> None:
        """Step the plant for ``duration_s``: each axis in whole steps, at least one, of
        ``step_s``, or of ``contact_step_s`` while a contact needs the finer step (``_in_contact``)."""
        self._update_linkage_gravity()  # once per advance: the pose moves little in a few ms
        self._clear_m = None
        for i, command in enumerate(self.spools):
            p = self._cylinders[i]
            spool = self.spool_positions[i]
            n = max(1, round(duration_s / (self.cfg.contact_step_s if self._in_contact(i) else self.cfg.step_s)))
            dt = duration_s / n
            # the lag's exact step for a command held over the step: right at any step size
            tau = p.spool_time_constant_s
            alpha = 1.0 - math.exp(-dt / tau) if tau > 0.0 else 1.0
            if abs(spool) <= p.spool_overlap and abs(command) <= p.spool_overlap:  # both in the dead band
                self.spool_positions[i] = spool + (1.0 - (1.0 - alpha) ** n) * (command - spool)
                self._step_locked(i)  # locked: one step is all
                continue
            limit = self._free_limit_m(i, duration_s)
            fast = None if limit is None else hy.free_steps(p, self.states[i], spool, command, alpha, n, dt,
                                                             self._linkage_gravity_n[i], limit)
            if fast is not None:  # nothing but gravity on it over the whole advance
                self.states[i], self.spool_positions[i] = fast
                self._free_side_effects(i)
                continue
            for _ in range(n):
                spool += alpha * (command - spool)
                self.states[i] = self._step_axis(i, spool, dt)
            self.spool_positions[i] = spool
        self.t_s += duration_s

    def _free_limit_m(self, i: int, duration_s: float) -> float | None:
        """The stroke up to which axis ``i`` meets nothing but gravity during this advance (None:
        it may meet the ground): short of the end stop, the object's surface, the wall."""
        y_max = self._stroke_max[i]
        if i == GLOVE:
            return y_max if self.object is None else min(y_max, self._y_touch_m)
        if i == SWING:
            return min(y_max, self.cfg.environment.wall_swing_stroke_m)
        # Boom and arm: clear of the ground by more than the glove can travel in the advance
        # (the pose at the advance's start, for both).
        if self._clear_m is None:
            self._clear_m = self.cfg.boom_arm.tip_m(self.states[BOOM].y_m, self.states[ARM].y_m)[1] - \
                self.cfg.environment.ground_z_m
        return y_max if self._clear_m > GROUND_CLEARANCE_M and duration_s <= MAX_FREE_ADVANCE_S else None

    def _free_side_effects(self, i: int) -> None:
        """What a free step leaves: no push from the ground (boom, arm), no grip (glove)."""
        if i in (BOOM, ARM):
            self.ground_normal_n = 0.0
        elif i == GLOVE and self.object is not None:
            self._object_compression_m = self.grip_n = 0.0

    def _in_contact(self, i: int) -> bool:
        """Boom and arm while the ground pushes on the glove: the ground couples the two, each
        stepped with the other's state from before its step, and a coarse step lets the pair
        chatter on the soil. The other contacts (object, wall, end stops) load one axis alone,
        whose implicit step holds them at any step size."""
        return i in (BOOM, ARM) and self.ground_normal_n > 0.0

    def _step_locked(self, i: int) -> None:
        """A locked axis's step, remembered: with the same inputs (its state, the gravity on it,
        the axes its loads couple it to, the object) it gives the same state, and most axes stand
        locked most of the time. (A locked step's result does not depend on its length.)"""
        if i in (BOOM, ARM):
            coupled = (self.states[BOOM], self.states[ARM])
        elif i == GLOVE:
            coupled = (self.object, self._object_compression_m, self.grip_n)
        else:
            coupled = ()
        key = (self.states[i], self._linkage_gravity_n[i], coupled)
        memo = self._locked[i]
        if memo is not None and memo[0] == key:
            self.states[i] = memo[1]
            self._set_side_effects(i, memo[2])
            return
        self.states[i] = self._step_axis(i, 0.0, self.cfg.step_s)
        self._locked[i] = (key, self.states[i], self._side_effects(i))

    def _side_effects(self, i: int) -> tuple[float, ...]:
        """What an axis's step sets beside its state: the ground's push (boom, arm), the grip (glove)."""
        if i in (BOOM, ARM):
            return (self.ground_normal_n,)
        return (self.grip_n, self._object_compression_m) if i == GLOVE else ()

    def _set_side_effects(self, i: int, values: tuple[float, ...]) -> None:
        if i in (BOOM, ARM):
            (self.ground_normal_n,) = values
        elif i == GLOVE:
            self.grip_n, self._object_compression_m = values

    def _step_axis(self, i: int, spool: float, dt: float) -> hy.CylinderState:
        p = self._cylinders[i]
        s = self.states[i]
        load, stiffness, damping = hy.end_stop_load(p, s.y_m)
        load += hy.gravity_load(p, s.y_m) + self._linkage_gravity_n[i]
        env = self.cfg.environment
        if i in (BOOM, ARM):
            b, a = self.states[BOOM], self.states[ARM]
            loads, k, self.ground_normal_n = env.ground_loads(self.cfg.boom_arm, b.y_m, a.y_m, b.v_mps, a.v_mps)
            load += loads[0 if i == BOOM else 1]
            stiffness += k[0 if i == BOOM else 1]
        elif i == SWING:
            wall, k, c = env.wall_load(s.y_m, s.v_mps)
            load, stiffness, damping = load + wall, stiffness + k, damping + c
        if i == GLOVE and self.object is not None:
            d = self.cfg.linkage.finger_distance_m(s.y_m)
            closing = self.object.width_m - d
            if closing > 0.0:
                jac = self.cfg.linkage.jacobian(s.y_m)
                force, k_tip, share = self._contact(closing)
                self.grip_n = force
                # Virtual work: a tip force F resists the piston with F·J, stiffness k·J².
                load += force * jac
                stiffness += k_tip * jac * jac
                damping += self.object.damping_ns_per_m * share * jac * jac
            else:
                self._object_compression_m = self.grip_n = 0.0
        return hy.step(p, s, spool, load, stiffness, damping, dt)

    LIFT_GRIP_N = 1000.0  # a squeeze that holds the block

    def _update_linkage_gravity(self) -> None:
        k = self.cfg.boom_arm
        held = self.object is not None and self.object.name == "concrete" and self.grip_n > self.LIFT_GRIP_N
        self.payload_kg = self.cfg.environment.block_mass_kg if held and self.ground_normal_n == 0.0 else 0.0
        if k.boom_mass_kg or k.arm_mass_kg or self.payload_kg:
            pose = (self.states[BOOM].y_m, self.states[ARM].y_m, self.payload_kg)
            if pose != self._gravity_pose:  # boom and arm locked: the same pose, the same gravity
                self._gravity_pose = pose
                self._linkage_gravity_n[BOOM], self._linkage_gravity_n[ARM] = k.gravity_n(*pose)

    def _contact(self, closing_m: float) -> tuple[float, float, float]:
        """(tip force, its stiffness, the object's share of a closing increment) for a closing δ.

        The object and the forks are springs in series: δ = δ_o + F(δ_o)/k_f. Newton's method
        from the last step's δ_o (the contact moves little per step) finds the object's δ_o.
        """
        k_f = self.cfg.fork_stiffness_n_per_m
        x = min(max(self._object_compression_m, 0.0), closing_m)
        for _ in range(4):
            force, k_o = self.object.reaction(x)
            g = x + force / k_f - closing_m
            if abs(g) < 1e-9:
                break
            x = min(max(x - g / (1.0 + k_o / k_f), 0.0), closing_m)
        force, k_o = self.object.reaction(x)
        self._object_compression_m = x
        share = k_f / (k_o + k_f)
        return force, k_o * share, share

    def sense(self) -> tuple[list[float], list[float], list[float]]:
        """(stroke_m, p_c_pa, p_r_pa) per axis, as the sensors report them."""
        states = self.states
        return self._sensors.read([s.y_m for s in states], [s.p_c_pa for s in states], [s.p_r_pa for s in states],
                                  self._stroke_max)
