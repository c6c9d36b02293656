"""The simulated machine's surroundings: the ground under the glove, the wall, a lifted block."""


import pytest

from common.axes import ARM, AXES, BOOM, GLOVE, SWING
from slave.sim.machine import SimulatedMachine
from slave.sim.plant import default_plant

PLANT = default_plant()


def _drive(m: SimulatedMachine, axis: int, spool: float, seconds: float) -> None:
    spools = [0.0] * len(AXES)
    spools[axis] = spool
    m.command(spools)
    for _ in range(round(seconds / 0.005)):
        m.advance(0.005)


def test_the_ground_holds_the_boom_up_and_the_cylinder_feels_it():
    m = SimulatedMachine(PLANT)
    free = m.driving_force_n(BOOM)
    assert m.cfg.boom_arm.tip_m(m.states[BOOM].y_m, m.states[ARM].y_m)[1] > m.cfg.environment.ground_z_m
    _drive(m, BOOM, -0.6, 6.0)  # lower the boom onto the ground and keep pulling it down
    assert m.ground_normal_n > 1000.0
    z = m.cfg.boom_arm.tip_m(m.states[BOOM].y_m, m.states[ARM].y_m)[1]
    assert z == pytest.approx(m.cfg.environment.ground_z_m, abs=0.05)  # stopped at the ground
    assert m.driving_force_n(BOOM) < free - 1000.0  # the cylinder now pulls against the ground


def test_the_swing_meets_the_wall():
    m = SimulatedMachine(PLANT)
    _drive(m, SWING, 0.8, 4.0)
    assert m.states[SWING].y_m == pytest.approx(m.cfg.environment.wall_swing_stroke_m, abs=0.01)
    assert m.driving_force_n(SWING) > 2000.0


def test_a_gripped_block_weighs_on_the_boom_once_off_the_ground():
    m = SimulatedMachine(PLANT)
    m.place_object(m.cfg.concrete)
    _drive(m, GLOVE, 0.8, 8.0)  # close on the block and keep squeezing
    assert m.grip_n > SimulatedMachine.LIFT_GRIP_N and m.payload_kg == m.cfg.environment.block_mass_kg
    y_boom, y_arm = m.states[BOOM].y_m, m.states[ARM].y_m
    empty, loaded = (m.cfg.boom_arm.gravity_n(y_boom, y_arm, kg)[0] for kg in (0.0, m.payload_kg))
    assert loaded > empty + 0.5 * 9.81 * m.payload_kg
    assert m.driving_force_n(BOOM) == pytest.approx(loaded, rel=0.05)  # the boom holds the block too


def test_no_contact_in_the_papers_pose():
    m = SimulatedMachine(PLANT)
    m.advance(0.5)
    assert m.ground_normal_n == 0.0 and m.payload_kg == 0.0
    assert m.states[SWING].y_m < m.cfg.environment.wall_swing_stroke_m
