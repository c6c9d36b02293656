"""The safety case: its table as data (``case``), and the report that fills it from evidence (``report``)."""
