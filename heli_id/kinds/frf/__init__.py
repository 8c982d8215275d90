"""The frf model kind."""
