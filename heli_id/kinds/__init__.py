"""Model kinds, one package each."""
