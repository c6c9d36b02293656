"""Experiments on the simulated machine: the paper re-run, calibrations."""
