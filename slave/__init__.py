"""The machine side: the slave node and, in ``sim``, the simulated machine.

The machine profile (``profile``: which CAN devices, which frames and signals; ``profiles/``
ships teleforce's own and a J1939 machine), the devices it describes (``devices``: frames to
per-axis readings and spools to frames, through the profile's DBC), the CAN bus (``can_bus``, the
one module that imports ``can``), the geometry that turns strokes and pressures into d and f_s (``geometry``),
the velocity servo and estimator per cylinder (``servo``), the grasp guard (``grasp_guard``),
the fail-safe latch and the machine's ownership (``safety``, ``ownership``), the slave's cycle
(``core``) and its process (``node``).

Never imports ``master``.
"""
