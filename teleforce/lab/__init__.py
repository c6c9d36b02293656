"""The lab and its faults: hosts in network namespaces (``hosts``), the fault campaign
(``faults``), bad input on the command key (``rogue``), the user-space relay that impairs a link
(``relay``) and the watch on the host's own freezes (``hostwatch``)."""
