"""The PyBullet simulation of a Franka Emika Panda: teaching, impedance replay, drill and saw tasks.

Modules, bottom up:

- :mod:`~app.sim.robot`: the Panda (pybullet_data ``franka_panda/panda.urdf``): state,
  Jacobian, gravity/Coriolis torques, IK; the only place quaternions change order
  (``xyzw_from_wxyz``, ``wxyz_from_xyzw``);
- :mod:`~app.sim.rotations`: small-array quaternion maths (w, x, y, z) for the 1 kHz loop;
- :mod:`~app.sim.controller`: Cartesian impedance control (docs/method.md#impedance-control);
- :mod:`~app.sim.scenes`: the drilling machine's handwheel, the two-person saw and free space,
  each owning its task (start pose, drag guide, scripted teacher, replay figures and check);
- :mod:`~app.sim.metrics`: task figures of recorded runs (strokes, signed progress);
- :mod:`~app.sim.reports`: the typed snapshot, live feedback and replay report, and the
  report's words (shared by the API, the page, the 3D viewer and the CLI);
- :mod:`~app.sim.world`: one PyBullet DIRECT client with robot and scene, and the run guard;
- :mod:`~app.sim.teacher`: the virtual hand, the compliant arm, the scripted drill teacher;
- :mod:`~app.sim.recorder`: runs recorded as :class:`~app.demo.Demonstration`;
- :mod:`~app.sim.tasks`: :func:`~app.sim.tasks.teach_scripted` and
  :func:`~app.sim.tasks.replay_skill`;
- :mod:`~app.sim.service`: :class:`~app.sim.service.SimService`, the one thread that owns
  PyBullet, driven through a queue by the routes of :mod:`app.api.sim`.

PyBullet is imported only when a world is built (never at import of this package).
"""
