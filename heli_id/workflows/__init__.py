"""Workflows: a command's work end to end over the library layers (running an experiment, validation, simulation, the demo, batches)."""
