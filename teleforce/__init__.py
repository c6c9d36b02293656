"""Composition root: the ``teleforce`` command (``cli``), wiring master and slave.

The nodes' command lines (``roles``), the demo and the process launcher (``demo``, ``launch``),
the closed loop in one process (``loop``), and a group per kind of work, each with its own
``cli``: ``experiments``, ``bench``, ``lab``, ``tools``, ``identify``, ``soak``, ``safety``.
"""

__version__ = "0.1.0"
