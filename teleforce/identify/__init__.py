"""System identification of the simulated machine (``teleforce identify``).

``params`` names what may be freed (dotted paths into the plant, or the scenario's operator),
``targets`` matches reported figures by re-running the paper's scenario, ``recording`` matches a
machine's recording by replaying its valve commands (output error), ``fit`` is the bounded least
squares with its uncertainty, ``report`` writes the plant, the report and the figure, ``run``
ties them together, ``cli`` holds the command line.
"""
