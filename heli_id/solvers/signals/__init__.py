"""Signal processing shared by the fits: spectra, noise levels, steady levels, free oscillations, decimation."""
