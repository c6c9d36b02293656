"""The simulated machine's physics: free motion under f_pre, objects, stall, lock, stops, sensors."""

import math

import numpy as np
import pytest

from common.axes import GLOVE
from common import control_law as law
from common.law_config import ControlLawConfig
from master.operator_sim import FreeMotion, MoveTo, ScriptedOperator
from slave.sim import hydraulics as hy
from slave.sim.machine import SimulatedMachine
from slave.sim.plant import MachineConfig
from slave.sim.objects import Foam, RigidBlock, Tyre
from teleforce.loop import ClosedLoop, LoopConfig

LAW = ControlLawConfig()


def _steady(machine: SimulatedMachine, spool: float, seconds: float = 0.4) -> None:
    machine.command([spool, 0.0, 0.0, 0.0])
    machine.advance(seconds)


# The identified machine's glove sits on an open-centre circuit, whose pump pressure at a small
# opening does not break the piston free (test below): it moves from about 0.3 closing, 0.5 opening.
@pytest.mark.parametrize("plant,spool", [
    *((None, u) for u in (0.4, 0.6, 1.0, -0.6, -1.0)),
    *(("textbook", u) for u in (0.1, 0.3, 0.6, 1.0, -0.1, -0.3, -0.6, -1.0))])
def test_free_motion_force_stays_under_f_pre(plant, spool):
    m = SimulatedMachine(MachineConfig() if plant == "textbook" else None)
    m.states[GLOVE] = hy.CylinderState(y_m=0.12)
    _steady(m, spool)
    s = m.states[GLOVE]
    f_s = m.driving_force_n(GLOVE)
    f_pre = float(law.f_pre_n(s.v_mps, LAW.f_pre, LAW, f_s))
    assert abs(s.v_mps) > 0.003 and math.copysign(1, s.v_mps) == math.copysign(1, spool)
    assert abs(f_s) < abs(f_pre) - 150.0  # a margin for sensor noise, as the paper's offset


def test_open_centre_pushes_with_a_force_that_grows_with_the_opening():
    """The glove against an end stop: its stall force rises with the spool on the open-centre
    machine (P_0/(1 − u)², up to the relief), and is the relief's at any opening on the closed-centre one."""
    def stall_n(plant, spool):
        m = SimulatedMachine(plant)
        m.states[GLOVE] = hy.CylinderState(y_m=m.cfg.glove.geometry.stroke_m)
        _steady(m, spool, 0.3)
        return m.driving_force_n(GLOVE)

    open_centre = SimulatedMachine().cfg
    assert open_centre.glove.pump_flow_m3ps > 0.0
    forces = [stall_n(open_centre, u) for u in (0.2, 0.4, 0.6, 0.8)]
    assert all(b > 1.3 * a for a, b in zip(forces, forces[1:])), forces
    p0 = open_centre.glove.standby_pa
    u = (0.4 - open_centre.glove.spool_overlap) / (1.0 - open_centre.glove.spool_overlap)
    assert forces[1] == pytest.approx(open_centre.glove.geometry.a_c_m2 * p0 / (1.0 - u) ** 2, rel=0.05)
    closed = [stall_n(MachineConfig(), u) for u in (0.2, 0.8)]
    assert closed[0] == pytest.approx(closed[1], rel=0.02) and closed[0] > 10e3


def test_free_motion_in_the_closed_loop_never_grasps():
    """Noise, estimator lag and accelerations included: T = 0 over a whole free-motion run."""
    loop = ClosedLoop(LoopConfig(seed=3))
    op = ScriptedOperator([MoveTo("A", 0.6, 0.45), FreeMotion("A", amplitudes=(0.3, 0.6, 0.9, 1.0)),
                           MoveTo("A", -1.0, 0.6), MoveTo("A", 1.0, 0.2)])
    gains, speeds = [], []
    while True:
        sensed = loop.sense()
        y_m = op.command(loop.t_s, loop.last_t_r, sensed[3])
        if op.done:
            break
        c = loop.step(y_m, sensed)
        gains.append(c.reaction.gain)
        speeds.append(abs(c.ydot_s_mps))
    assert len(gains) > 1000 and max(speeds) > 0.07
    assert max(gains) == 0.0


def _squeeze(obj, stick=0.3, after_contact_s=1.5):
    """Close on obj with a steady stick; return (compression, f_s) after_contact_s past contact.

    On the textbook machine: these tests check the physics, not the identified parameters."""
    loop = ClosedLoop(LoopConfig(machine=MachineConfig()))
    loop.machine.place_object(obj)
    contact_t = None
    while loop.t_s < 30.0:
        sensed = loop.sense()
        loop.step(stick, sensed)
        if contact_t is None and loop.machine.object_compression_m() > 0.0:
            contact_t = loop.t_s
        if contact_t is not None and loop.t_s - contact_t >= after_contact_s:
            return loop.machine.object_compression_m(), loop.machine.driving_force_n(GLOVE)
    raise AssertionError("never reached the object")


def test_foam_compresses_and_concrete_does_not():
    plant = MachineConfig()
    foam_x, foam_f = _squeeze(plant.foam)
    concrete_x, concrete_f = _squeeze(plant.concrete)
    tyre_x, _ = _squeeze(plant.tyre)
    assert concrete_x < 0.003  # the block does not deform: millimetres of structural give
    assert foam_x > 0.10  # 1.5 s of slow closing crushes the sponge by over 10 cm
    assert concrete_x < tyre_x < foam_x
    assert concrete_f > 11e3  # pushing a rigid block, the servo ends at the stall force


def test_stall_forces_are_the_paper_limits():
    for spool, limit in ((1.0, 11.7e3), (-1.0, -6.8e3)):
        m = SimulatedMachine()
        m.states[GLOVE] = hy.CylinderState(y_m=0.1)
        m.place_object(RigidBlock(size_m=(m.finger_distance_m - 0.001 if spool > 0 else 0.1, 0.15, 0.2), across=0))
        if spool < 0:  # push the glove open against its end stop instead
            m.place_object(None)
        _steady(m, spool, 3.0)
        assert m.driving_force_n(GLOVE) == pytest.approx(limit, rel=0.02)


def test_neutral_valve_locks_the_boom_under_its_weight():
    m = SimulatedMachine()
    y0 = m.states[2].y_m
    m.command([0.0, 0.0, 0.0, 0.0])
    m.advance(2.0)
    assert m.states[2].y_m == y0
    # the weight it holds: the cylinder's own term and the linkage's share in this pose
    gravity = hy.gravity_load(m.cfg.cylinders[2], y0) + m.cfg.boom_arm.gravity_n(y0, m.states[3].y_m)[0]
    assert gravity > 1000.0 and m.driving_force_n(2) == pytest.approx(gravity, rel=1e-6)


def test_end_stops_hold():
    m = SimulatedMachine()
    m.states[GLOVE] = hy.CylinderState(y_m=0.2)
    _steady(m, 1.0, 3.0)
    assert m.states[GLOVE].y_m == pytest.approx(m.cfg.cylinders[GLOVE].geometry.stroke_m, abs=1e-3)
    assert m.finger_distance_m == pytest.approx(-0.135, abs=0.005)


def test_implicit_step_is_stable_on_stiff_contact_at_a_coarse_step():
    fine = SimulatedMachine(MachineConfig(step_s=0.001))
    coarse = SimulatedMachine(MachineConfig(step_s=0.01))
    for m in (fine, coarse):
        m.place_object(RigidBlock(size_m=(0.5, 0.15, 0.2), across=0))
        _steady(m, 0.5, 3.0)
    assert fine.object_compression_m() == pytest.approx(coarse.object_compression_m(), rel=0.05)
    assert abs(coarse.states[GLOVE].v_mps) < 1e-4


def test_spool_follows_its_command_with_a_lag():
    m = SimulatedMachine()
    m.command([1.0, 0.0, 0.0, 0.0])
    m.advance(0.02)  # one time constant
    assert m.spool_positions[GLOVE] == pytest.approx(1.0 - math.exp(-1.0), abs=0.03)


def test_sensors_are_noisy_and_quantised():
    m = SimulatedMachine(seed=5)
    readings = [m.sense() for _ in range(400)]
    strokes = np.array([r[0][1] for r in readings])
    pressures = np.array([r[1][2] for r in readings])
    lsb_y, lsb_p = m.cfg.sensors.stroke_lsb_m, m.cfg.sensors.pressure_lsb_pa
    assert np.allclose(strokes / lsb_y, np.round(strokes / lsb_y))
    assert np.allclose(pressures / lsb_p, np.round(pressures / lsb_p))
    assert 5e3 < pressures.std() < 2e4  # σ = 10 kPa
    assert abs(pressures.mean() - m.states[2].p_c_pa) < 3e3


def test_an_object_cannot_be_placed_in_a_closed_glove():
    m = SimulatedMachine()
    m.states[GLOVE] = hy.CylinderState(y_m=0.2)
    with pytest.raises(ValueError, match="open only"):
        m.place_object(Tyre())


def test_foam_densifies_to_hard():
    foam = Foam()
    _, k_plateau = foam.reaction(0.3 * foam.width_m)
    _, k_dense = foam.reaction(0.85 * foam.width_m)
    assert k_dense > 100 * k_plateau
