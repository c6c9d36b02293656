"""Bring-up of a real machine (``teleforce bringup``): the checklist from a new machine to a checked one."""
