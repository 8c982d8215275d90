"""The virtual rigs: simulated experiment logs with known truth, from the model definitions."""
