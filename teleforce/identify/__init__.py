"""System identification of the simulated machine (``teleforce identify``).

``params`` names what may be freed (dotted paths into the plant, or the scenario's operator),
``targets`` reads reported figures and scores a run against them, ``objective`` re-runs the
paper's scenario for them, ``recording`` matches a machine's recording by replaying its valve
commands (output error), ``fit`` is the bounded least squares with its uncertainty, ``report``
writes the plant, the report and the figure, ``run`` ties them together, ``cli`` holds the
command line.
"""
