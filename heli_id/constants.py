"""Physical constants, stated once.

``GRAVITY`` is the local acceleration of gravity every experiment uses unless the record's
metadata says otherwise (``g`` [m/s²], ``--set g=9.8067``): the CE150 manual's and the Quanser
lab reports' value, so that their check figures reproduce. ``KGF`` is the definition of the
kilogram-force (standard gravity, exact): a unit conversion, not the local gravity.
"""

GRAVITY = 9.81          # m/s², default local gravity (metadata ``g`` overrides)
KGF = 9.80665           # N per kgf, by definition
