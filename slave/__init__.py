"""The machine side: velocity servo per cylinder, estimators and (in ``sim``) the simulated machine."""
