"""Tools around the machine: the recorder and replay (``record``), the CAN listener
(``canlog``), the browser display (``display``) and the site's certificates (``certs``)."""
