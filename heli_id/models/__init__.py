"""One symbolic model definition per rig (CasADi), used for simulation, fitting and
linearisation."""
