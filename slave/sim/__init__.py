"""The simulated machine: the plant as data (``plant``: the plant files and ``MachineConfig``),
the machine built from it (``machine``: hydraulics, linkage, objects, environment and sensors,
stepped in simulated time), and the process that plays the machine's CAN devices (``process``,
``valve_driver``)."""
