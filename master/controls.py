"""The controls by name, and what each one is made of.

``conventional`` and ``improved`` are the paper's laws; ``guarded`` is improved with the slave's
grasp guard asked for (``slave.grasp_guard``); ``mediated`` is guarded with the master's local
grasp model and the passivity controller on the stick (``master.grasp_model``,
``master.passivity``). The master, the demo and the experiments take these names.
"""

from __future__ import annotations

# control → (the law's mode, the slave's grasp guard asked for, the master's local model and TDPA)
CONTROLS: dict[str, tuple[str, bool, bool]] = {
    "conventional": ("conventional", False, False),
    "improved": ("improved", False, False),
    "guarded": ("improved", True, False),
    "mediated": ("improved", True, True),
}
CONTROL_HELP = ("guarded: improved, with the slave's grasp guard; mediated: guarded, with T_r from the master's "
                "local grasp model and a passivity controller on the stick")
