"""Hammerstein–Wiener models (``heli-id fit hw``, MATLAB ``nlhw``): static input maps, a linear
block, a static output map (:mod:`.maps`, :mod:`.linear`, :mod:`.estimator`, :mod:`.model`,
:mod:`.experiment`)."""
