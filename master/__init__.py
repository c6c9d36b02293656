"""The operator station: the master node and everything it computes.

The controls (``controls``), the reaction law per axis (``reaction``, ``core``), mediated
control's grasp model and passivity controller (``mediated``, ``grasp_model``, ``passivity``),
the latency policy and the station's safety (``latency_policy``, ``safety``), the operators
(``operator``, what the node asks of one; ``operator_sim``, the scripted one; ``arm_model``, a
hand on the stick; ``perception``, the noticeable torque's measurement), the scenarios
(``scenario``, ``work_script``), the stick patterns and joystick drivers (``sticks``,
``joystick_sdl``, ``joystick_evdev``) and the node's process (``node``).

Never imports ``slave``.
"""
