"""The machine's four hydraulic axes, in the order every per-axis array uses."""

AXES: tuple[str, ...] = ("glove", "swing", "boom", "arm")
GLOVE = 0
SWING = 1
BOOM = 2
ARM = 3
