"""The rig kind: a rig's merged parameter file as a model."""
