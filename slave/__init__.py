"""The machine side: the slave node and, in ``sim``, the simulated machine.

The CAN codec and bus (``can_codec`` from ``teleforce.dbc``; ``can_bus``, the one module that
imports ``can``), the geometry that turns strokes and pressures into d and f_s (``geometry``),
the velocity servo and estimator per cylinder (``servo``), the grasp guard (``grasp_guard``),
the fail-safe latch and the machine's ownership (``safety``, ``ownership``), the slave's cycle
(``core``) and its process (``node``).

Never imports ``master``.
"""
