"""Model files bundled with heli-id (by name: ``ce150``, ``quanser``, ``quanser-laas``): usable
by name, and examples of the format (:mod:`heli_id.models.modelfile`)."""
