"""The simulated machine: hydraulics, fork glove, objects and sensors, stepped in simulated time."""
