"""The arx model kind."""
