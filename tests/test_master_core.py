"""The master's cycle without I/O: when a command goes out."""

import pytest

from master.core import MasterConfig, MasterCore
from master.operator import OperatorInput

CENTRE = (0.0,) * 4


def test_a_command_every_second_cycle_and_at_once_on_a_switch_change():
    core = MasterCore(MasterConfig(command_every=2))
    held = OperatorInput(CENTRE, enable=True, estop=False)
    due = [core.command_due(held) for _ in range(6)]
    assert due == [True, False, True, False, True, False]  # the first at once, then every second
    assert core.command_due(OperatorInput(CENTRE, enable=False, estop=False))  # enable released: now
    assert core.command_due(OperatorInput(CENTRE, enable=False, estop=True))  # e-stop pressed: now
    assert not core.command_due(OperatorInput(CENTRE, enable=False, estop=True))
    assert core.command_due(OperatorInput(CENTRE, enable=False, estop=True))


def test_every_cycle_when_asked_and_a_bad_setting_refused():
    core = MasterCore(MasterConfig(command_every=1))
    held = OperatorInput(CENTRE, enable=True, estop=False)
    assert all(core.command_due(held) for _ in range(5))
    with pytest.raises(ValueError, match="command_every"):
        MasterConfig(command_every=0)
