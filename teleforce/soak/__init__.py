"""The soak: the whole system for hours, under faults (``teleforce soak``)."""
