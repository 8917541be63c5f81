"""HTTP API: one router per resource (health, demos, models, collaboration, schemas).

The simulation and teaching routes (``app.api.sim``) belong to the simulation service.
"""
