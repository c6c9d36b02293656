"""The operator station: the paper's control law, operator models and (later) the master node."""
