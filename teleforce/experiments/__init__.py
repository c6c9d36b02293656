"""Experiments on the simulated machine: the paper re-run (``paper``, with its figures), latency
sweeps in simulated time and live (``latency``, ``latency_sim``, ``latency_live``), the work
scenario (``work``), and the calibrations (``calibrate``, ``calibrate_axes``)."""
