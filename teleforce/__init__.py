"""Composition root: the ``teleforce`` command line and experiments wiring master and slave."""

__version__ = "0.1.0"
