"""The PyBullet simulation of a Franka Emika Panda: teaching, impedance replay, drill and saw tasks.

PyBullet is imported only when a simulation is built (never at import of this package), and a
:class:`~app.sim.service.SimService` owns it from a single thread.
"""
