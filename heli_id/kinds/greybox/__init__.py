"""The greybox model kind."""
