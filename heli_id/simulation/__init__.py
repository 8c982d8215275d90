"""Simulation of identified models: controllers, plants, excitation signals."""
