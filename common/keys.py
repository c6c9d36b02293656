"""Zenoh key expressions of one machine, ``teleforce/<machine>/...`` (docs/protocol.md)."""

from __future__ import annotations

import re
from dataclasses import dataclass

from common.config import require

DEFAULT_MACHINE = "ex5"
_NAME = re.compile(r"^[A-Za-z0-9_\-]{1,64}$")


def valid_name(name: str) -> bool:
    """A machine, role or id: letters, digits, '-' and '_' (no key-expression wildcards)."""
    return bool(_NAME.match(name))


@dataclass(frozen=True, slots=True)
class Keys:
    machine: str = DEFAULT_MACHINE

    def __post_init__(self) -> None:
        require(valid_name(self.machine), f"machine name {self.machine!r}: use letters, digits, '-' or '_'")

    @property
    def root(self) -> str:
        return f"teleforce/{self.machine}"

    @property
    def cmd(self) -> str:
        return f"{self.root}/cmd"

    @property
    def state(self) -> str:
        return f"{self.root}/state"

    @property
    def estop(self) -> str:
        return f"{self.root}/estop"

    @property
    def reaction(self) -> str:
        return f"{self.root}/reaction"

    @property
    def everything(self) -> str:
        return f"{self.root}/**"

    @property
    def event(self) -> str:
        return f"{self.root}/event"

    def latency(self, side: str) -> str:
        return f"{self.root}/latency/{side}"

    @property
    def sim_object(self) -> str:
        return f"{self.root}/sim/object"

    @property
    def sim_world(self) -> str:
        return f"{self.root}/sim/world"

    def alive(self, role: str, node_id: str) -> str:
        require(valid_name(role) and valid_name(node_id), "role and id: letters, digits, '-' or '_'")
        return f"{self.root}/alive/{role}/{node_id}"

    def alive_all(self, role: str = "*") -> str:
        return f"{self.root}/alive/{role}/*"
