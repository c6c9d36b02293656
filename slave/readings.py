"""What a machine's devices give the slave, whatever the profile: per-axis readings from frames,
frames for the spools (``slave.devices`` for a DBC, ``slave.canopen_devices`` for CANopen)."""

from __future__ import annotations

from typing import NamedTuple, Protocol

from slave.profile import MachineProfile

SENSORS = ("stroke", "p_cap", "p_rod")


class Reading(NamedTuple):
    kind: str  # stroke | p_cap | p_rod (SI units) | status (the driver's state) | spool_actual | fault
    axis: int  # the axis; for a fault, the device (a CANopen node id)
    value: float | str  # for a fault, its cause: device_lost, device_state, emergency


class Frame(NamedTuple):
    frame_id: int
    data: bytes
    extended: bool


class MachineDevices(Protocol):
    """What the slave's core needs of a machine's devices, whatever the profile."""

    profile: MachineProfile
    names: dict[int, str]  # the devices a fault reading names, by number

    def decode(self, frame_id: int, data: bytes, now_s: float = 0.0) -> list[Reading]:
        """The readings a frame carries ([] if none); FrameError when it is malformed."""

    def poll(self, now_s: float, running: bool) -> list[Reading]:
        """The devices' faults that hold now (a lost device, one in the wrong state)."""

    def command_frames(self, spools, now_s: float | None = None) -> list[Frame]:
        """The frames that carry the spools (and whatever the devices' protocol sends with them)."""

    @property
    def driver_timeout_s(self) -> float:
        """The valve drivers' own command timeout (the longest, where they differ)."""
